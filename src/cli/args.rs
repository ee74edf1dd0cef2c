//! The `biplane` command line's clap definitions: every subcommand, flag, default and help
//! text. `main.rs` parses them and hands each subcommand's arguments to its `run`.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use super::bench_args::BenchCommand;
use crate::drr::Backend;

/// biplane: 3D bone motion from biplane X-ray video.
#[derive(Parser)]
#[command(version, about)]
pub struct Cli {
    /// What to do; without one, the desktop app opens on the demo study.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Open the desktop app on a study (default: the small demo, generated on first use).
    App(App),
    /// Assemble a study.json from a CT (or bone volumes), two image folders and two calibrations.
    NewStudy(NewStudy),
    /// Describe a study (study.json or Autoscoper .cfg), a volume or an image folder.
    Info(Info),
    /// Write a demo study: a simulated arm phantom filmed by a biplane C-arm, with truth.
    Demo(Demo),
    /// Render the DRR of a bone at a pose as a 16-bit PNG (or its edges over the X-ray).
    Drr(Drr),
    /// Register one bone in one frame and print the pose and cost.
    Register(Register),
    /// Find bones' poses in one frame from nothing (or from clicks), for `track --init`.
    Init(InitPose),
    /// Track bones frame by frame from a start pose, writing a pose CSV as it goes.
    Track(Track),
    /// Track the trials of a manifest, several at a time, resuming each trial's pose CSV.
    ///
    /// MANIFEST is JSON: {"trials": [{"study": PATH, "out": PATH, "bones": ["radius",
    /// "ulna"], "from": N, "to": M, "init": "truth", "seed": 1, "settings": {...},
    /// "preprocess": {...}}, ...]}; each trial is one `biplane track STUDY --resume` run and
    /// its fields mean what track's options mean (defaults as there; settings and preprocess
    /// an object or the name of a JSON file), paths relative to the manifest's folder. A
    /// trial whose CSV holds every bone-frame of its range is skipped, a half-done one
    /// continues where it stopped. A line on stderr as each trial ends, then a table (per
    /// trial its bone-frames in the CSV, new in this run, suspect, failed, seconds). A trial
    /// fails when it cannot be set up or run (missing study, bad settings, unreadable CSV,
    /// ...) or when every bone-frame of its range failed; it never stops the others, and
    /// the exit status is non-zero when any trial failed.
    Batch(Batch),
    /// Radiostereometric analysis: bone poses from the beads seen in both views.
    Rsa(Rsa),
    /// Compare two pose files bone by bone (accuracy table).
    Validate(Validate),
    /// Smooth tracked poses over time, weighted by their standard deviations: pulled to a
    /// constant-velocity motion where the images are unsure, kept where they are sure.
    Smooth(Smooth),
    /// Validation report: per bone and anatomical DOF errors of A against B (Table 1 layout),
    /// and the repeatability between two trials by TOST.
    Compare(Compare),
    /// Benchmarks.
    Bench {
        /// Which benchmark.
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Joint angles, translations and a point's path of one bone relative to another.
    Kinematics(Kinematics),
    /// Simulate the multiple-CT method (screw interpolation between key frames) and compare.
    Multict(Multict),
    /// Calibrate one view's camera from a calibration object: the markers' lab positions and
    /// their pixels in the view, fitted by a normalised DLT refined on the reprojection error.
    Calibrate(Calibrate),
    /// Write a study's poses (or the whole study) for another tool: Autoscoper `.tra` files,
    /// one per bone in Autoscoper's volume frame, a whole Autoscoper trial (`.cfg` 1.1,
    /// MayaCam calibrations, TIFF frames and volumes, and `.tra` files with --poses), or
    /// XMALab rigid-body transformation CSVs.
    Export(Export),
}

/// How registration runs, shared by `register`, `track` and the demo benchmarks.
#[derive(Debug, clap::Args)]
pub struct EngineArgs {
    /// X-ray pre-processing: a JSON file, or the JSON object itself (fields left out keep
    /// their defaults), e.g. `{"inpaint_beads": false}` to leave the beads in,
    /// `{"background_sigma_px": 60}`.
    #[arg(long)]
    pub preprocess: Option<PathBuf>,
    /// DRR backend.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Registration settings: a JSON file, or the JSON object itself; the defaults for the
    /// study's image width, with the fields it gives replaced.
    #[arg(long)]
    pub settings: Option<PathBuf>,
}

/// The arguments of `biplane app`.
#[derive(Debug, clap::Args)]
pub struct App {
    /// A study.json or Autoscoper .cfg.
    pub study: Option<PathBuf>,
}

/// The arguments of `biplane new-study`.
#[derive(Debug, clap::Args)]
pub struct NewStudy {
    /// The CT: DICOM folder, .nii/.nii.gz, .mha/.mhd, .nrrd/.nhdr or TIFF stack (without
    /// --labels: one bone named after the file).
    #[arg(long)]
    pub ct: Option<PathBuf>,
    /// Label volume on the CT grid, or a 3D Slicer segmentation (.seg.nrrd, on any grid:
    /// resampled onto the CT's; its segments are the bones, named as in Slicer).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Names of the labels of a label volume: an ITK-SNAP label description file, or a .csv
    /// of value,name rows.
    #[arg(long, requires = "labels")]
    pub label_names: Option<PathBuf>,
    /// Bone names of the labels, e.g. radius=1,ulna=2 (default: "label N" for each label).
    /// With a Slicer segmentation or --label-names it only renames the labels named there.
    #[arg(long, value_parser = crate::io::study_assembly::parse_bone_labels)]
    pub bones: Option<std::collections::BTreeMap<String, u16>>,
    /// A bone given as its own volume (repeatable).
    #[arg(long)]
    pub bone_volume: Vec<PathBuf>,
    /// Voxel size of TIFF stacks, mm: X,Y,Z.
    #[arg(long, value_parser = parse_spacing)]
    pub spacing: Option<[f64; 3]>,
    /// AP image folder, or multi-frame DICOM, video (.avi, .mp4, .mov, .mkv; needs ffmpeg) or
    /// Phantom .cine.
    #[arg(long)]
    pub ap: PathBuf,
    /// LAT image folder, or multi-frame DICOM, video or .cine.
    #[arg(long)]
    pub lat: PathBuf,
    /// AP calibration (MayaCam, XMALab DLT, 3x4 projection).
    #[arg(long)]
    pub ap_calib: PathBuf,
    /// LAT calibration.
    #[arg(long)]
    pub lat_calib: PathBuf,
    /// Frames per second (default: the rate the videos or .cine files record, else 30).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Exposure time of LAT frame 0 after AP frame 0 (s).
    #[arg(long, default_value_t = 0.0)]
    pub lat_offset: f64,
    /// Study name (default: the output file's name).
    #[arg(long)]
    pub name: Option<String>,
    /// The study file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Anatomical roles of bones, e.g. rad_dcm_cropped=radius,mc3=third_metacarpal (others are
    /// guessed from their names; roles: humerus, radius, ulna, third_metacarpal, femur, ...).
    #[arg(long, value_parser = crate::model::role::parse_roles)]
    pub role: Option<std::collections::BTreeMap<String, crate::model::BoneRole>>,
}

/// The arguments of `biplane info`.
#[derive(Debug, clap::Args)]
pub struct Info {
    /// The study, trial, volume (.nii/.nii.gz/.mha/.mhd/.tif/DICOM folder) or image folder.
    pub path: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane demo`.
#[derive(Debug, clap::Args)]
pub struct Demo {
    /// Output folder: new, empty, or an earlier demo's (any other is refused).
    #[arg(long)]
    pub out: PathBuf,
    /// phantom-rotation or plri-dislocation.
    #[arg(long, default_value = "phantom-rotation")]
    pub trial: String,
    /// small (256 px, seconds) or full (1024 px, minutes).
    #[arg(long, default_value = "small")]
    pub size: String,
    /// Seed of the noise and of the motion's speed profile.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Variant of anatomy, C-arm geometry, calibration error and acquisition (0: the standard
    /// demo; see docs/DEMO_VARIANTS.md). The true factors are written to variant.json.
    #[arg(long, default_value_t = 0)]
    pub variant: u32,
    /// Film only the first N frame pairs (default: all of the size's).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Vary only one factor group of the variant, the others nominal (a one-factor-at-a-time
    /// sweep): anatomy, geometry, calibration, timing, noise or pincushion.
    #[arg(long)]
    pub only: Option<String>,
}

/// The arguments of `biplane drr`.
#[derive(Debug, clap::Args)]
pub struct Drr {
    /// The study file.
    pub study: PathBuf,
    /// Bone name, or "all".
    #[arg(long)]
    pub bone: String,
    /// Frame index (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// View name.
    #[arg(long)]
    pub view: String,
    /// Pose CSV (default: poses.csv beside the study, else its truth.csv).
    #[arg(long)]
    pub pose: Option<PathBuf>,
    /// Output size WxH (default: the view's).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Draw the DRR's edges over the X-ray frame instead.
    #[arg(long)]
    pub overlay: bool,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// DRR backend.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
}

/// The arguments of `biplane register`.
#[derive(Debug, clap::Args)]
pub struct Register {
    /// The study file.
    pub study: PathBuf,
    /// Bone name.
    #[arg(long)]
    pub bone: String,
    /// Frame index (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Start pose: a pose CSV, `truth` (demo), `perturb:DEG,MM[@CSV]` (the CSV's pose,
    /// else the demo truth, moved), or Autoscoper `.tra` files (comma separated, one per
    /// bone, named BONE.tra or TRIAL_BONE.tra). Default: the demo truth when the study has
    /// one, else the pose `biplane init` finds (said on stderr).
    #[arg(long)]
    pub init: Option<String>,
    /// Seed of the perturbation and the optimiser.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How registration runs.
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane init`.
#[derive(Debug, clap::Args)]
pub struct InitPose {
    /// The study file.
    pub study: PathBuf,
    /// Bones, comma separated, or `all` (searched largest first, each found one modelled in
    /// the DRRs of the next).
    #[arg(long, default_value = "all")]
    pub bone: String,
    /// Frame index (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// A click on the bone, `VIEW=U,V` (full-resolution px, u right, v down; one bone only):
    /// one per view at the bone's centre, or two per view along its long axis in the same
    /// order in both views.
    #[arg(long)]
    pub click: Vec<String>,
    /// Seed of the optimiser.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Distinct candidates given the full registration and reported.
    #[arg(long, default_value_t = 3)]
    pub candidates: usize,
    /// The pose CSV to write (the best pose of each bone at the frame).
    #[arg(long)]
    pub out: PathBuf,
    /// Search options (JSON object of `InitOptions` fields, e.g. `{"search_px": 110}`);
    /// `--candidates` and `--seed` set those two.
    #[arg(long)]
    pub options: Option<String>,
    /// Known poses (a pose CSV) to judge the candidates and each stage of the search against,
    /// for the report only (default: `truth.csv` beside a demo study).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// How registration runs.
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Print JSON: per bone the candidates (pose row-major, cost, seconds), the margin.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane track`.
#[derive(Debug, clap::Args)]
pub struct Track {
    /// The study file.
    pub study: PathBuf,
    /// Bones, comma separated, or `all` (default: every bone of the study).
    #[arg(long)]
    pub bones: Option<String>,
    /// First frame.
    #[arg(long, default_value_t = 0)]
    pub from: usize,
    /// Last frame (inclusive; default the last); smaller than --from tracks backwards.
    #[arg(long)]
    pub to: Option<usize>,
    /// Start poses at --from: a pose CSV, `truth` (truth.csv beside a demo study),
    /// `perturb:DEG,MM[@CSV]` (the CSV's poses, else the demo truth, each bone moved by a
    /// seeded random turn and shift), or Autoscoper `.tra` files (comma separated, one per
    /// bone, named BONE.tra or TRIAL_BONE.tra). Default: the demo truth when the study has
    /// one, else the poses `biplane init` finds at --from (written to OUT.start.csv beside
    /// --out).
    #[arg(long)]
    pub init: Option<String>,
    /// Seed of a perturbed start (bone k of --bones draws from seed + k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output pose CSV.
    #[arg(long, default_value = "poses.csv")]
    pub out: PathBuf,
    /// Continue an interrupted run in --out: each bone after its own last row, with its
    /// motion history (a row cut short by the interruption is dropped and redone).
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// Replace a non-empty --out (refused without --resume or --force).
    #[arg(long)]
    pub force: bool,
    /// How registration runs.
    #[command(flatten)]
    pub engine: EngineArgs,
    /// After tracking, also write the smoothed poses (`biplane smooth` with its defaults)
    /// to this CSV (without a value: P.smoothed.csv beside --out P.csv); --out keeps the raw
    /// poses.
    #[arg(long, num_args = 0..=1, value_name = "CSV")]
    pub smooth: Option<Option<PathBuf>>,
}

/// The arguments of `biplane smooth`.
#[derive(Debug, clap::Args)]
pub struct Smooth {
    /// The study file (its bone models give the centroids and principal axes).
    pub study: PathBuf,
    /// Tracked poses with their standard deviations (`biplane track`'s CSV).
    #[arg(long)]
    pub poses: PathBuf,
    /// Output pose CSV: the same rows and columns, smoothed poses and their standard
    /// deviations (the posterior's with the error frames share added back).
    #[arg(long)]
    pub out: PathBuf,
    /// Bones to smooth, comma separated (default: all of --poses; the others are copied).
    #[arg(long)]
    pub bones: Option<String>,
    /// The motion model: velocity (the second differences are small) or acceleration (the
    /// third).
    #[arg(long, value_enum, default_value_t)]
    pub motion: crate::track::smooth::MotionModel,
    /// The measured standard deviations: given (as the tracker wrote them) or fitted (each
    /// principal axis's times a factor chosen from the trajectory's own scatter, by REML
    /// with the motion's variance; the factors are in the summary).
    #[arg(long, value_enum, default_value_t)]
    pub noise: crate::track::smooth::NoiseScale,
    /// Standard deviations DEG,MM of the measured rows that give none (default: such a row
    /// is an error).
    #[arg(long, value_name = "DEG,MM")]
    pub sd: Option<String>,
    /// A truth to judge the raw and the smoothed poses against (rotation and translation MAE
    /// and worst frame per bone, as `validate` measures them).
    #[arg(long, value_name = "CSV")]
    pub truth: Option<PathBuf>,
    /// With --truth, only these frames (`A..B` inclusive, or `N`).
    #[arg(long, value_name = "A..B", requires = "truth")]
    pub frames: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane export`.
#[derive(Debug, clap::Args)]
pub struct Export {
    /// The study file (study.json or Autoscoper .cfg).
    pub study: PathBuf,
    /// Pose CSV to export (required for `tra` and `xmalab`).
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// Layout of the `.tra` rows (`tra` only; a trial's are column order).
    #[arg(long, value_enum, default_value_t = TraOrder::Columns)]
    pub layout: TraOrder,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// What `biplane export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// `OUT/{bone}.tra` for every bone.
    Tra,
    /// A whole Autoscoper trial in OUT (docs/AUTOSCOPER.md).
    AutoscoperTrial,
    /// XMALab's rigid-body transformation CSVs, one per bone (docs/XMALAB.md).
    Xmalab,
}

/// The row layout of an exported `.tra`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TraOrder {
    /// The 4x4 matrix column after column (Autoscoper's "Column").
    Columns,
    /// The 4x4 matrix row after row (Autoscoper's "Row").
    Rows,
    /// x, y, z (mm), yaw, pitch, roll (degrees).
    Xyzypr,
}

/// The arguments of `biplane batch`.
#[derive(Debug, clap::Args)]
pub struct Batch {
    /// The manifest (JSON; see `biplane batch --help`).
    pub manifest: PathBuf,
    /// Trials run at a time; the cores (RAYON_NUM_THREADS, else all of the machine's) are
    /// split evenly between them, each job in a thread pool of its own.
    #[arg(long, default_value_t = 1, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub jobs: usize,
    /// Run only trials[N] of the manifest (from 0), e.g. one trial per Slurm array task.
    #[arg(long)]
    pub trial: Option<usize>,
    /// DRR backend, shared by the jobs.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
}

/// The arguments of `biplane rsa`.
#[derive(Debug, clap::Args)]
pub struct Rsa {
    /// The study file (study.json or Autoscoper .cfg).
    pub study: PathBuf,
    /// Bones, comma separated.
    #[arg(long, default_value = "radius,ulna")]
    pub bones: String,
    /// Output pose CSV (with fre_mm, beads, status, max_ray_mm columns).
    #[arg(long, default_value = "rsa.csv")]
    pub out: PathBuf,
    /// Bead diameter (mm).
    #[arg(long, default_value_t = 1.0)]
    pub bead_mm: f64,
    /// Bead CSV (bead,bone,x_mm,y_mm,z_mm in the CT frame) instead of finding them in the CT.
    #[arg(long)]
    pub beads_ct: Option<PathBuf>,
    /// First frame.
    #[arg(long, default_value_t = 0)]
    pub from: usize,
    /// Last frame (inclusive; default the last).
    #[arg(long)]
    pub to: Option<usize>,
    /// XMALab 2D points (File > Export 2D Points: one file, or repeat the option for one file
    /// per marker) to use instead of detecting the beads; row N is frame N of the study.
    #[arg(long = "points-2d", conflicts_with = "points_3d")]
    pub points_2d: Vec<PathBuf>,
    /// XMALab 3D points (File > Export 3D Points: one file, or repeat the option for one file
    /// per marker), in the world frame of the study's calibration, to fit instead of
    /// detecting the beads; row N is frame N of the study (with XMALab's Frame column, its
    /// frame N is the study's frame N - 1).
    #[arg(long = "points-3d")]
    pub points_3d: Vec<PathBuf>,
    /// With --points-2d or --points-3d: MARKER=BONE, which bone a marker is on (repeat, or
    /// comma separated); markers not named may go to any bone without named markers.
    #[arg(long = "marker-bone", value_delimiter = ',')]
    pub marker_bone: Vec<String>,
    /// With --points-2d: the points count from 1 (XMALab's "count from 1" export option).
    #[arg(long = "points-one-based")]
    pub points_one_based: bool,
    /// With --points-2d: y counts up from the bottom (XMALab's "y up" export option).
    #[arg(long = "points-y-up")]
    pub points_y_up: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane validate`.
#[derive(Debug, clap::Args)]
pub struct Validate {
    /// Poses to judge.
    #[arg(long)]
    pub poses: PathBuf,
    /// Reference poses.
    #[arg(long)]
    pub truth: PathBuf,
    /// Study for the bone centroids, a study.json or Autoscoper .cfg (default: study.json
    /// beside --truth).
    #[arg(long)]
    pub study: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane compare`.
#[derive(Debug, clap::Args)]
pub struct Compare {
    /// Poses to judge.
    #[arg(long)]
    pub a: PathBuf,
    /// Reference poses (truth, RSA).
    #[arg(long)]
    pub b: PathBuf,
    /// The study (bone models and CT labels for the anatomical frames).
    #[arg(long)]
    pub study: PathBuf,
    /// Landmarks JSON (default: suggested from the bone shapes).
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Poses to judge in a second trial (needs --b2).
    #[arg(long, requires = "b2")]
    pub trial2: Option<PathBuf>,
    /// Reference poses of the second trial.
    #[arg(long, requires = "trial2")]
    pub b2: Option<PathBuf>,
    /// Equivalence margin of the rotations (deg).
    #[arg(long, default_value_t = crate::validation::study::DEFAULT_MARGIN_DEG)]
    pub margin_deg: f64,
    /// Equivalence margin of the translations (mm).
    #[arg(long, default_value_t = crate::validation::study::DEFAULT_MARGIN_MM)]
    pub margin_mm: f64,
    /// Pair the two trials frame by frame (repeated runs on the same images).
    #[arg(long)]
    pub paired: bool,
    /// Write the Markdown report here too.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON instead of Markdown.
    #[arg(long)]
    pub json: bool,
}

/// What `kinematics` and `multict` share: the study, the poses, the pair and its point, the
/// landmarks and the outputs.
#[derive(Debug, clap::Args)]
pub struct PairArgs {
    /// The study file.
    pub study: PathBuf,
    /// Pose CSV.
    #[arg(long)]
    pub poses: PathBuf,
    /// moving:reference: bone names or roles (radius:humerus finds the study's bones with
    /// those roles). Default: radius:humerus, else third_metacarpal:radius (a wrist).
    #[arg(long)]
    pub pair: Option<String>,
    /// Landmark of the moving bone to follow.
    #[arg(long)]
    pub point: Option<String>,
    /// Landmarks JSON (default: suggested from the bone shapes).
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

// Help lists options by display order (numbered 0, 1, ... as declared: --poses 0, --pair 1,
// --point 2, --landmarks 3, ...), ties by name: --smooth at 2 follows --point, --frames at 3
// precedes --landmarks, each where it stood before the shared options were one group.

/// The arguments of `biplane kinematics`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("point", |a| a.help(
    "Landmark of the moving bone to follow (default: radial_head_centre for the radius)"
)))]
pub struct Kinematics {
    /// Study, poses, pair, point, landmarks and outputs.
    #[command(flatten)]
    pub inputs: PairArgs,
    /// Zero-lag low-pass cutoff (Hz) for extra smoothed columns.
    #[arg(long, display_order = 2)]
    pub smooth: Option<f64>,
    /// Smooth the poses first with `biplane smooth`'s smoother (its defaults; the poses
    /// need their standard deviations), and report the kinematics of the smoothed poses.
    #[arg(long, display_order = 2)]
    pub smooth_poses: bool,
}

/// The arguments of `biplane multict`.
#[derive(Debug, clap::Args)]
pub struct Multict {
    /// Study, poses, pair, point, landmarks and outputs.
    #[command(flatten)]
    pub inputs: PairArgs,
    /// Key frames, comma separated (default: first, 1/4, 1/2, 3/4, last).
    #[arg(long, value_delimiter = ',', display_order = 3)]
    pub frames: Option<Vec<usize>>,
}

/// The arguments of `biplane calibrate`.
#[derive(Debug, clap::Args)]
pub struct Calibrate {
    /// The object's markers in the lab frame: CSV `name,x_mm,y_mm,z_mm`.
    #[arg(long)]
    pub object: PathBuf,
    /// The markers' pixels in the view: CSV `name,u,v` (u the column to the right, v the row
    /// down, pixel centres at integers).
    #[arg(long)]
    pub points: PathBuf,
    /// A calibration image (TIFF/PNG file, multi-frame DICOM or image folder): its size is
    /// the camera's.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// The image size WxH (px), when no --image is given.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Where to save the camera (without it the fit is only reported).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// mayacam2 (Autoscoper's MayaCam 2.0) or inline (study.json's camera object). Default:
    /// inline for a .json --out, else mayacam2.
    #[arg(long, value_enum)]
    pub format: Option<crate::calibrate::CameraFileFormat>,
    /// Allow markers of the object that --points does not click (outside the field).
    #[arg(long)]
    pub allow_unseen: bool,
    /// Only flag outliers; keep them in the fit.
    #[arg(long)]
    pub keep_outliers: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `X,Y,Z` voxel size (mm, each positive).
fn parse_spacing(text: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().map_err(|e| format!("{s:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|a| a.is_finite() && *a > 0.0) => Ok([*x, *y, *z]),
        _ => Err("expected three positive numbers X,Y,Z (mm)".into()),
    }
}

/// `WxH` image size (pixels, each positive).
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or("expected WxH, e.g. 512x512")?;
    let parse = |s: &str| {
        s.parse::<u32>()
            .ok()
            .filter(|v| *v > 0)
            .ok_or(format!("{s:?} is not a positive integer"))
    };
    Ok((parse(w)?, parse(h)?))
}
