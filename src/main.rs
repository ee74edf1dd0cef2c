//! The `biplane` command line: parses arguments with clap and runs a subcommand from
//! [`biplane::cli`], or, with no subcommand or `biplane app [STUDY]`, opens the desktop app
//! ([`biplane::app`]) on the study (default: the small demo). Errors are printed with their
//! cause chain and exit with status 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Parser, Subcommand};

use biplane::app::{BiplaneApp, StudySource};
use biplane::cli::kinematics::{KinematicsOptions, Pair};
use biplane::cli::multict::MultiCtOptions;
use biplane::cli::{
    bench, capture, compare, demo, drr, info, kinematics, multict, new_study, rsa, scan, track,
    validate,
};
use biplane::drr::{Backend, create_renderer};
use biplane::io::atomic::write_atomic;
use biplane::io::pose_csv::{PoseTable, read_pose_csv};
use biplane::io::study_file::load_study;
use biplane::kinematics::landmarks::read_landmarks;
use biplane::kinematics::{LandmarkSet, Side};
use biplane::model::Study;
use biplane::phantom::{DemoSize, Trial};
use biplane::track::preprocess::PreprocessOptions;
use biplane::track::{RegistrationSettings, TrackEvent};
use biplane::validation::format_markdown;

/// biplane: 3D bone motion from biplane X-ray video.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// What to do; without one, the desktop app opens on the demo study.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the desktop app on a study (default: the small demo, generated on first use).
    App {
        /// A study.json or Autoscoper .cfg.
        study: Option<PathBuf>,
    },
    /// Assemble a study.json from a CT (or bone volumes), two image folders and two calibrations.
    NewStudy {
        /// The CT: DICOM folder, .nii/.nii.gz, .mha/.mhd or TIFF stack (without --labels: one
        /// bone named after the file).
        #[arg(long)]
        ct: Option<PathBuf>,
        /// Label volume on the CT grid.
        #[arg(long)]
        labels: Option<PathBuf>,
        /// Bone names of the labels, e.g. radius=1,ulna=2 (default: "label N" for each label).
        #[arg(long, value_parser = biplane::io::study_assembly::parse_bone_labels)]
        bones: Option<std::collections::BTreeMap<String, u16>>,
        /// A bone given as its own volume (repeatable).
        #[arg(long)]
        bone_volume: Vec<PathBuf>,
        /// Voxel size of TIFF stacks, mm: X,Y,Z.
        #[arg(long, value_parser = parse_spacing)]
        spacing: Option<[f64; 3]>,
        /// AP image folder (or multi-frame DICOM).
        #[arg(long)]
        ap: PathBuf,
        /// LAT image folder (or multi-frame DICOM).
        #[arg(long)]
        lat: PathBuf,
        /// AP calibration (MayaCam, XMALab DLT, 3x4 projection).
        #[arg(long)]
        ap_calib: PathBuf,
        /// LAT calibration.
        #[arg(long)]
        lat_calib: PathBuf,
        /// Frames per second.
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Exposure time of LAT frame 0 after AP frame 0 (s).
        #[arg(long, default_value_t = 0.0)]
        lat_offset: f64,
        /// Study name (default: the output file's name).
        #[arg(long)]
        name: Option<String>,
        /// The study file to write.
        #[arg(long)]
        out: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Describe a study (study.json or Autoscoper .cfg), a volume or an image folder.
    Info {
        /// The study, trial, volume (.nii/.nii.gz/.mha/.mhd/.tif/DICOM folder) or image folder.
        path: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a demo study: a simulated arm phantom filmed by a biplane C-arm, with truth.
    Demo {
        /// Output folder: new, empty, or an earlier demo's (any other is refused).
        #[arg(long)]
        out: PathBuf,
        /// phantom-rotation or plri-dislocation.
        #[arg(long, default_value = "phantom-rotation")]
        trial: String,
        /// small (256 px, seconds) or full (1024 px, minutes).
        #[arg(long, default_value = "small")]
        size: String,
        /// Seed of the noise and of the motion's speed profile.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Render the DRR of a bone at a pose as a 16-bit PNG (or its edges over the X-ray).
    Drr {
        /// The study file.
        study: PathBuf,
        /// Bone name, or "all".
        #[arg(long)]
        bone: String,
        /// Frame index (0-based).
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// View name.
        #[arg(long)]
        view: String,
        /// Pose CSV (default: poses.csv beside the study, else its truth.csv).
        #[arg(long)]
        pose: Option<PathBuf>,
        /// Output size WxH (default: the view's).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Draw the DRR's edges over the X-ray frame instead.
        #[arg(long)]
        overlay: bool,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// DRR backend.
        #[arg(long, value_enum, default_value_t = Backend::Auto)]
        backend: Backend,
    },
    /// Register one bone in one frame and print the pose and cost.
    Register {
        /// The study file.
        study: PathBuf,
        /// Bone name.
        #[arg(long)]
        bone: String,
        /// Frame index (0-based).
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// Start pose: a pose CSV, `truth` (demo), or `perturb:DEG,MM[@CSV]` (the CSV's pose,
        /// else the demo truth, moved).
        #[arg(long, default_value = "truth")]
        init: String,
        /// Seed of the perturbation and the optimiser.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        engine: EngineArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Track bones frame by frame from a start pose, writing a pose CSV as it goes.
    Track {
        /// The study file.
        study: PathBuf,
        /// Bones, comma separated.
        #[arg(long, default_value = "radius,ulna")]
        bones: String,
        /// First frame.
        #[arg(long, default_value_t = 0)]
        from: usize,
        /// Last frame (inclusive; default the last); smaller than --from tracks backwards.
        #[arg(long)]
        to: Option<usize>,
        /// Start poses at --from: a pose CSV, `truth` (truth.csv beside a demo study), or
        /// `perturb:DEG,MM[@CSV]` (the CSV's poses, else the demo truth, each bone moved by a
        /// seeded random turn and shift).
        #[arg(long, default_value = "truth")]
        init: String,
        /// Seed of a perturbed start (bone k of --bones draws from seed + k).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output pose CSV.
        #[arg(long, default_value = "poses.csv")]
        out: PathBuf,
        /// Continue an interrupted run in --out: each bone after its own last row, with its
        /// motion history (a row cut short by the interruption is dropped and redone).
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// Replace a non-empty --out (refused without --resume or --force).
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        engine: EngineArgs,
    },
    /// Radiostereometric analysis: bone poses from the beads seen in both views.
    Rsa {
        /// The study file (study.json or Autoscoper .cfg).
        study: PathBuf,
        /// Bones, comma separated.
        #[arg(long, default_value = "radius,ulna")]
        bones: String,
        /// Output pose CSV (with fre_mm, beads, status, max_ray_mm columns).
        #[arg(long, default_value = "rsa.csv")]
        out: PathBuf,
        /// Bead diameter (mm).
        #[arg(long, default_value_t = 1.0)]
        bead_mm: f64,
        /// Bead CSV (bead,bone,x_mm,y_mm,z_mm in the CT frame) instead of finding them in the CT.
        #[arg(long)]
        beads_ct: Option<PathBuf>,
        /// First frame.
        #[arg(long, default_value_t = 0)]
        from: usize,
        /// Last frame (inclusive; default the last).
        #[arg(long)]
        to: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Compare two pose files bone by bone (accuracy table).
    Validate {
        /// Poses to judge.
        #[arg(long)]
        poses: PathBuf,
        /// Reference poses.
        #[arg(long)]
        truth: PathBuf,
        /// Study for the bone centroids, a study.json or Autoscoper .cfg (default: study.json
        /// beside --truth).
        #[arg(long)]
        study: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Validation report: per bone and anatomical DOF errors of A against B (Table 1 layout),
    /// and the repeatability between two trials by TOST.
    Compare {
        /// Poses to judge.
        #[arg(long)]
        a: PathBuf,
        /// Reference poses (truth, RSA).
        #[arg(long)]
        b: PathBuf,
        /// The study (bone models and CT labels for the anatomical frames).
        #[arg(long)]
        study: PathBuf,
        /// Landmarks JSON (default: suggested from the bone shapes).
        #[arg(long)]
        landmarks: Option<PathBuf>,
        /// Poses to judge in a second trial (needs --b2).
        #[arg(long, requires = "b2")]
        trial2: Option<PathBuf>,
        /// Reference poses of the second trial.
        #[arg(long, requires = "trial2")]
        b2: Option<PathBuf>,
        /// Equivalence margin of the rotations (deg).
        #[arg(long, default_value_t = compare::DEFAULT_MARGIN_DEG)]
        margin_deg: f64,
        /// Equivalence margin of the translations (mm).
        #[arg(long, default_value_t = compare::DEFAULT_MARGIN_MM)]
        margin_mm: f64,
        /// Pair the two trials frame by frame (repeated runs on the same images).
        #[arg(long)]
        paired: bool,
        /// Write the Markdown report here too.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print JSON instead of Markdown.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Joint angles, translations and a point's path of one bone relative to another.
    Kinematics {
        /// The study file.
        study: PathBuf,
        /// Pose CSV.
        #[arg(long)]
        poses: PathBuf,
        /// moving:reference bones.
        #[arg(long, default_value = "radius:humerus")]
        pair: String,
        /// Landmark of the moving bone to follow (default: radial_head_centre for the radius).
        #[arg(long)]
        point: Option<String>,
        /// Zero-lag low-pass cutoff (Hz) for extra smoothed columns.
        #[arg(long)]
        smooth: Option<f64>,
        /// Landmarks JSON (default: suggested from the bone shapes).
        #[arg(long)]
        landmarks: Option<PathBuf>,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Simulate the multiple-CT method (screw interpolation between key frames) and compare.
    Multict {
        /// The study file.
        study: PathBuf,
        /// Pose CSV.
        #[arg(long)]
        poses: PathBuf,
        /// moving:reference bones.
        #[arg(long, default_value = "radius:humerus")]
        pair: String,
        /// Landmark of the moving bone to follow.
        #[arg(long)]
        point: Option<String>,
        /// Key frames, comma separated (default: first, 1/4, 1/2, 3/4, last).
        #[arg(long, value_delimiter = ',')]
        frames: Option<Vec<usize>>,
        /// Landmarks JSON (default: suggested from the bone shapes).
        #[arg(long)]
        landmarks: Option<PathBuf>,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// DRR rendering speed on the demo radius, CPU and GPU, for several ROI and batch sizes.
    Drr {
        /// Study to use (default: the cached small phantom-rotation demo, made if missing).
        #[arg(long)]
        study: Option<PathBuf>,
        /// Bone to render.
        #[arg(long, default_value = "radius")]
        bone: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Capture range of single-frame registration: success rate from seeded starts moved by
    /// each size (deg and mm) away from the demo truth.
    Capture {
        #[command(flatten)]
        demo: DemoFrameArgs,
        /// Start perturbations, deg and mm alike, comma-separated.
        #[arg(long, default_value = "2,4,6,8,10", value_delimiter = ',')]
        sizes: Vec<f64>,
        /// Trials per size (at least one), with seeds 1 to this.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
        trials: u64,
        /// The seeds to run instead of 1 to --trials, comma-separated (a missed trial again).
        #[arg(long, value_delimiter = ',')]
        seeds: Vec<u64>,
    },
    /// The cost of one demo frame along each degree of freedom through the truth: the rise
    /// one step away per view and the fitted minimum (how well each DOF is seen).
    Scan {
        #[command(flatten)]
        demo: DemoFrameArgs,
        /// Step along each cut (deg and mm).
        #[arg(long, default_value_t = 0.5)]
        step: f64,
        /// Pyramid level (0 = full resolution). Default: the settings' finest level.
        #[arg(long)]
        level: Option<u32>,
        /// Start the registration from the truth turned this much about the long axis (deg),
        /// as a tracked frame starts from a prediction off by its error.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        start_turn: f64,
    },
}

/// What the single-frame demo benchmarks (`bench capture`, `bench scan`) share.
#[derive(Debug, clap::Args)]
struct DemoFrameArgs {
    /// A demo study (it needs `truth.csv` beside it).
    study: PathBuf,
    /// Bone.
    #[arg(long, default_value = "radius")]
    bone: String,
    /// Frame.
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Model the study's other bones at their true poses in every view, as tracking models
    /// them at their results (default: the bone alone in the DRRs).
    #[arg(long)]
    others: bool,
    #[command(flatten)]
    engine: EngineArgs,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// How registration runs, shared by `register`, `track` and the demo benchmarks.
#[derive(Debug, clap::Args)]
struct EngineArgs {
    /// X-ray pre-processing: a JSON file, or the JSON object itself (fields left out keep
    /// their defaults), e.g. `{"inpaint_beads": false}` to leave the beads in,
    /// `{"background_sigma_px": 60}`.
    #[arg(long)]
    preprocess: Option<PathBuf>,
    /// DRR backend.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    backend: Backend,
    /// Registration settings: a JSON file, or the JSON object itself; the defaults for the
    /// study's image width, with the fields it gives replaced.
    #[arg(long)]
    settings: Option<PathBuf>,
}

impl EngineArgs {
    /// The renderer, registration settings (defaults from `study`) and pre-processing
    /// options these name.
    fn setup(
        &self,
        study: &Path,
    ) -> anyhow::Result<(
        Box<dyn biplane::drr::DrrRenderer>,
        RegistrationSettings,
        PreprocessOptions,
    )> {
        Ok((
            create_renderer(self.backend)?,
            registration_settings(study, self.settings.as_deref())?,
            preprocess_options(self.preprocess.as_deref())?,
        ))
    }
}

/// A one-line terminal progress bar for tracking: bone-frames done, seconds per bone-frame, ETA.
#[derive(Default)]
struct ProgressBar {
    total: usize,
    done: usize,
    started: Option<Instant>,
}

impl ProgressBar {
    fn update(&mut self, event: &TrackEvent) {
        match event {
            TrackEvent::Started { total } => {
                self.total = *total;
                self.started = Some(Instant::now());
            }
            TrackEvent::FrameDone { bone, result } => {
                self.done += 1;
                let elapsed = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
                let per = elapsed / self.done as f64;
                let eta = per * (self.total.saturating_sub(self.done)) as f64;
                let width = 30;
                let filled = (self.done * width).checked_div(self.total).unwrap_or(width);
                eprint!(
                    "\r[{}{}] {}/{} {:.2} s/frame, ETA {:.0} s, {bone} frame {} cost {:.3} {}   ",
                    "#".repeat(filled),
                    "-".repeat(width - filled.min(width)),
                    self.done,
                    self.total,
                    per,
                    eta,
                    result.frame,
                    result.cost,
                    result.status.as_str()
                );
            }
            TrackEvent::Generation { .. } | TrackEvent::Finished { .. } => {}
        }
    }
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

fn landmarks_for(study: &Study, path: Option<&Path>) -> anyhow::Result<LandmarkSet> {
    Ok(match path.or(study.landmarks.as_deref()) {
        Some(p) => read_landmarks(p)?,
        None => kinematics::study_landmarks(study, Side::Right)?,
    })
}

/// The defaults for the image width of the study at `study`, with the fields that `file`
/// (JSON) gives replaced.
fn registration_settings(
    study: &Path,
    file: Option<&Path>,
) -> anyhow::Result<RegistrationSettings> {
    let opened = biplane::cli::open::open_study(study)?;
    let width = opened.views.first().map_or(1024, |v| v.camera.width);
    let defaults = RegistrationSettings::for_image_width(width);
    let Some(f) = file else {
        return Ok(defaults);
    };
    let settings = read_json(f, "registration settings", |text| {
        RegistrationSettings::from_json_over(text, &defaults)
    })?;
    if let Some(problem) = track::study_settings_problem(&opened, &settings) {
        anyhow::bail!("{}: {problem}", f.display());
    }
    Ok(settings)
}

/// The pre-processing options from a JSON file, or the defaults.
fn preprocess_options(file: Option<&Path>) -> anyhow::Result<PreprocessOptions> {
    let Some(f) = file else {
        return Ok(PreprocessOptions::default());
    };
    let options: PreprocessOptions = read_json(f, "pre-processing options", |text| {
        serde_json::from_str(text)
    })?;
    if let Some(problem) = options.filters.problem() {
        anyhow::bail!("{}: {problem}", f.display());
    }
    Ok(options)
}

/// `T` parsed by `parse` from `f`: the JSON object itself when the argument is one, else the
/// file it names; errors name the argument and say it is not valid `what`.
fn read_json<T>(
    f: &Path,
    what: &str,
    parse: impl FnOnce(&str) -> serde_json::Result<T>,
) -> anyhow::Result<T> {
    // An argument that is a JSON object itself, not a file name.
    if let Some(inline) = f.to_str().filter(|s| s.trim_start().starts_with('{')) {
        return parse(inline).with_context(|| format!("{inline}: not valid {what}"));
    }
    let text =
        std::fs::read_to_string(f).with_context(|| format!("cannot read {}", f.display()))?;
    parse(&text).with_context(|| format!("{}: not valid {what}", f.display()))
}

fn print_json(value: &impl serde::Serialize) -> anyhow::Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).context("serialising the report")?
    );
    Ok(())
}

/// Prints `report` as JSON or as its text rendering.
fn print_report<R: serde::Serialize>(
    report: &R,
    json: bool,
    text: impl Fn(&R) -> String,
) -> anyhow::Result<()> {
    if json {
        print_json(report)
    } else {
        print!("{}", text(report));
        Ok(())
    }
}

/// The study, pose table and landmarks that `kinematics` and `multict` start from.
fn kinematics_inputs(
    study: &Path,
    poses: &Path,
    landmarks: Option<&Path>,
) -> anyhow::Result<(Study, PoseTable, LandmarkSet)> {
    let study = load_study(study)?;
    let table = read_pose_csv(poses)?;
    let set = landmarks_for(&study, landmarks)?;
    Ok((study, table, set))
}

/// Opens the app window and runs it until it is closed.
fn run_app(study: Option<PathBuf>) -> anyhow::Result<()> {
    let source = study.map_or(StudySource::Demo, StudySource::Path);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1500.0, 950.0])
            .with_title("biplane"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "biplane",
        options,
        Box::new(move |cc| Ok(Box::new(BiplaneApp::new(&cc.egui_ctx, source)))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the app window: {e}"))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let Some(command) = cli.command else {
        return run_app(None);
    };
    match command {
        Command::App { study } => run_app(study)?,
        Command::NewStudy {
            ct,
            labels,
            bones,
            bone_volume,
            spacing,
            ap,
            lat,
            ap_calib,
            lat_calib,
            fps,
            lat_offset,
            name,
            out,
            json,
        } => {
            let parts = biplane::io::study_assembly::StudyParts {
                name: name.unwrap_or_else(|| {
                    out.file_stem()
                        .map_or("new study".into(), |s| s.to_string_lossy().into_owned())
                }),
                frame_rate_hz: fps,
                ct,
                spacing_mm: spacing,
                labels,
                bone_labels: bones.unwrap_or_default(),
                bone_volumes: bone_volume,
                views: new_study::biplane_views((&ap, &ap_calib), (&lat, &lat_calib), lat_offset),
            };
            let report = new_study::new_study(&parts, &out)?;
            print_report(&report, json, new_study::format_new_study)?;
        }
        Command::Info { path, json } => {
            let report = info::info(&path)?;
            print_report(&report, json, info::format_info)?;
        }
        Command::Demo {
            out,
            trial,
            size,
            seed,
        } => {
            let trial = Trial::from_name(&trial)
                .context("--trial must be phantom-rotation or plri-dislocation")?;
            let size = DemoSize::from_name(&size).context("--size must be small or full")?;
            let s = demo::run_demo(&out, trial, size, seed)?;
            println!(
                "{} ({} frames of {} px, {:.1} s)",
                s.study_file.display(),
                s.frames,
                s.image_px,
                s.seconds
            );
        }
        Command::Drr {
            study,
            bone,
            frame,
            view,
            pose,
            size,
            overlay,
            out,
            backend,
        } => {
            let renderer = create_renderer(backend)?;
            let args = drr::DrrArgs {
                study,
                bone,
                frame,
                view,
                poses: pose,
                size,
                overlay,
                out,
            };
            let max = drr::run_drr(&args, renderer.as_ref())?;
            println!(
                "{} ({}; largest line integral {max:.3})",
                args.out.display(),
                renderer.description()
            );
        }
        Command::Register {
            study,
            bone,
            frame,
            init,
            seed,
            engine,
            json,
        } => {
            let (renderer, settings, preprocess) = engine.setup(&study)?;
            let init = track::Init::parse(&init).map_err(anyhow::Error::msg)?;
            let r = track::run_register(
                &study,
                &bone,
                frame,
                &init,
                seed,
                &settings,
                preprocess,
                renderer.as_ref(),
            )?;
            if json {
                print_json(&r)?;
            } else {
                println!(
                    "{} frame {}: cost {:.4}, {} evaluations, {:.2} s",
                    r.bone, r.frame, r.cost, r.evaluations, r.seconds
                );
                for row in r.pose.chunks(4) {
                    println!(
                        "  {:>12.6} {:>12.6} {:>12.6} {:>12.4}",
                        row[0], row[1], row[2], row[3]
                    );
                }
                if let (Some(s), Some(e)) = (r.start_error, r.error) {
                    println!(
                        "error vs truth: start {:.3} deg / {:.3} mm -> {:.3} deg / {:.3} mm",
                        s[0], s[1], e[0], e[1]
                    );
                }
            }
        }
        Command::Track {
            study,
            bones,
            from,
            to,
            init,
            seed,
            out,
            resume,
            force,
            engine,
        } => {
            let (renderer, settings, preprocess) = engine.setup(&study)?;
            let args = track::TrackArgs {
                study,
                bones: track::parse_bones(&bones),
                from,
                to,
                init: track::Init::parse(&init).map_err(anyhow::Error::msg)?,
                seed,
                out,
                resume,
                force,
                preprocess,
            };
            let cancel = AtomicBool::new(false);
            let mut bar = ProgressBar::default();
            let summary = track::run_track(
                &args,
                &settings,
                renderer.as_ref(),
                &cancel,
                &mut |e| bar.update(e),
                &mut |note| eprintln!("{note}"),
            )?;
            eprintln!();
            println!(
                "{}: {} bone-frames ({} suspect, {} failed), {:.2} s per bone-frame on {}",
                args.out.display(),
                summary.done,
                summary.suspect,
                summary.failed,
                summary.seconds_per_bone_frame,
                renderer.description()
            );
            if summary.done > 0 && summary.failed == summary.done {
                anyhow::bail!(
                    "every one of the {} bone-frames failed: check the start poses (--init) \
                     and --settings",
                    summary.done
                );
            }
        }
        Command::Rsa {
            study,
            bones,
            out,
            bead_mm,
            beads_ct,
            from,
            to,
            json,
        } => {
            let args = rsa::RsaArgs {
                study,
                bones: track::parse_bones(&bones),
                out,
                bead_mm,
                beads_ct,
                from,
                to,
            };
            let (report, _) = rsa::run_rsa(&args, &mut |msg| eprintln!("{msg}"))?;
            print_report(&report, json, rsa::format_rsa)?;
        }
        Command::Validate {
            poses,
            truth,
            study,
            json,
        } => {
            let report = validate::validate(&poses, &truth, study.as_deref())?;
            print_report(&report, json, validate::format_validate)?;
        }
        Command::Compare {
            a,
            b,
            study,
            landmarks,
            trial2,
            b2,
            margin_deg,
            margin_mm,
            paired,
            out,
            json,
        } => {
            let args = compare::CompareArgs {
                a,
                b,
                study,
                landmarks,
                trial2: trial2.zip(b2),
                margin_deg,
                margin_mm,
                paired,
            };
            let report = compare::compare(&args)?;
            if let Some(out) = &out {
                write_atomic(out, format_markdown(&report).as_bytes())?;
            }
            print_report(&report, json, format_markdown)?;
        }
        Command::Bench {
            what: BenchCommand::Drr { study, bone, json },
        } => {
            let study = match study {
                Some(s) => s,
                None => {
                    demo::cached_demo(Trial::PhantomRotation, DemoSize::Small, &mut |msg, f| {
                        eprintln!("{:3.0}% {msg}", f * 100.0)
                    })?
                }
            };
            let (result, gpu) = bench::bench_drr(&study, &bone, &Default::default())?;
            if json {
                print_json(&result)?;
            } else {
                print!("{}", bench::format_bench(&result, &gpu));
            }
        }
        Command::Bench {
            what:
                BenchCommand::Capture {
                    demo,
                    sizes,
                    trials,
                    seeds,
                },
        } => {
            let (renderer, settings, preprocess) = demo.engine.setup(&demo.study)?;
            let config = capture::CaptureConfig {
                bone: demo.bone,
                frame: demo.frame,
                sizes,
                seeds: if seeds.is_empty() {
                    (1..=trials).collect()
                } else {
                    seeds
                },
                others: demo.others,
                preprocess,
            };
            let rows = capture::run_capture(
                &demo.study,
                &config,
                &settings,
                renderer.as_ref(),
                &mut |done, total| eprint!("\rtrial {done}/{total}"),
            )?;
            eprintln!();
            print_report(&rows, demo.json, |r| capture::format_capture(r))?;
        }
        Command::Bench {
            what:
                BenchCommand::Scan {
                    demo,
                    step,
                    level,
                    start_turn,
                },
        } => {
            let (renderer, settings, preprocess) = demo.engine.setup(&demo.study)?;
            let config = scan::ScanConfig {
                bone: demo.bone,
                frame: demo.frame,
                step,
                level,
                others: demo.others,
                start_turn_deg: start_turn,
                preprocess,
            };
            let rows = scan::run_scan(&demo.study, &config, &settings, renderer.as_ref())?;
            print_report(&rows, demo.json, |r| scan::format_scan(r, step))?;
        }
        Command::Kinematics {
            study,
            poses,
            pair,
            point,
            smooth,
            landmarks,
            out,
            json,
        } => {
            let (study, table, set) = kinematics_inputs(&study, &poses, landmarks.as_deref())?;
            let options = KinematicsOptions {
                pair: Pair::parse(&pair).map_err(anyhow::Error::msg)?,
                point,
                smooth_hz: smooth,
                events: Default::default(),
            };
            let report = kinematics::kinematics(&study, &set, &table, &poses, &options)?;
            kinematics::write_kinematics_csv(&out, &report)?;
            print_report(&report, json, kinematics::format_kinematics)?;
        }
        Command::Multict {
            study,
            poses,
            pair,
            point,
            frames,
            landmarks,
            out,
            json,
        } => {
            let (_, table, set) = kinematics_inputs(&study, &poses, landmarks.as_deref())?;
            let options = MultiCtOptions {
                pair: Pair::parse(&pair).map_err(anyhow::Error::msg)?,
                point,
                key_frames: frames,
                events: Default::default(),
            };
            let report = multict::multict(&set, &table, &poses, &options)?;
            multict::write_multict_csv(&out, &report)?;
            print_report(&report, json, multict::format_multict)?;
        }
    }
    Ok(())
}

/// Turns off Mesa's Vulkan device-select layer (its documented switch `NODEVICE_SELECT=1`)
/// when there is no desktop session (`XDG_RUNTIME_DIR` unset or not absolute): opening the
/// GPU renderer, the layer would try to reach a Wayland display, and libwayland would print
/// "error: XDG_RUNTIME_DIR is invalid or not set in the environment." although nothing
/// failed. The layer only orders the adapters, which the renderer ranks itself.
#[allow(unsafe_code)]
fn quiet_vulkan_device_select() {
    let session = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_absolute());
    if !session && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: called first in `main`, before any other thread exists that could read the
        // environment at the same time.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn main() -> ExitCode {
    quiet_vulkan_device_select();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each cause shown once: library errors already include their
/// source's text in their own message, so a cause that the previous message contains is
/// skipped.
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        if !text.contains(&msg) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&msg);
        }
    }
    text
}
