//! The `biplane bench` subcommands' clap definitions: each benchmark's flags, defaults and help
//! text (the other subcommands' are in [`super::args`]).

use std::path::PathBuf;

use clap::Subcommand;

use super::args::EngineArgs;
use crate::drr::Backend;

/// The benchmarks of `biplane bench`.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// DRR rendering speed on the demo radius, CPU and GPU, for several ROI and batch sizes.
    Drr(BenchDrr),
    /// Capture range of single-frame registration: success rate from seeded starts moved by
    /// each size (deg and mm) away from the demo truth; with --init auto or assisted, of the
    /// first-pose search instead (from nothing, or from one click per view at the projected
    /// centroid moved by each size in px). It borrows from the truth what a tracker would
    /// estimate: the bone's LAT delay (its motion over one frame from the next frame's truth)
    /// and, with --others, the other bones' poses.
    Capture(Capture),
    /// The cost of one demo frame along each degree of freedom through the truth: the rise
    /// one step away per view and the fitted minimum (how well each DOF is seen).
    Scan(Scan),
    /// Tracking accuracy over the demo's variants: each variant's demo (cached; generated
    /// once) tracked from a start 2 deg / 2 mm off the truth at the first frame (as `track
    /// --init perturb:2,2`) with the default tracking settings (or --settings), and judged
    /// against its truth with the errors of `validate` (per frame the rotation angle of
    /// R_a^T R_b in deg and the distance between the bone centroids in mm): per variant and
    /// bone their MAEs over the frames, the frame of the largest of each, the frames the
    /// tracker marked suspect and failed, and the tracking wall time per bone-frame (demo
    /// generation excluded); then per trial and bone the median (the upper one of an even
    /// count) and the worst of the MAEs over the variants.
    Accuracy(BenchAccuracy),
    /// Calibration from a synthetic object through the full demo's AP and LAT cameras: 64
    /// markers filling a 150 mm cube, clicks perturbed by seeded Gaussian noise, held-out
    /// markers' RMS (px), source error (mm) and residual RMS (px) over the draws.
    Calibrate(BenchCalibrate),
    /// The first-pose search (`biplane init`) on the demo: seeded random frames, every bone,
    /// from nothing and from one click per view at the projected centroid moved by a seeded
    /// offset, each bone searched alone, then the frame registered from the found poses as
    /// `track --init` starts (the bones together); success within 0.5 deg / 0.5 mm of the
    /// truth after that registration, median errors (and the search's own) and seconds.
    Init(BenchInit),
}

/// The arguments of `biplane bench init`.
#[derive(Debug, clap::Args)]
pub struct BenchInit {
    /// phantom-rotation, plri-dislocation, or all.
    #[arg(long, default_value = "all")]
    pub trial: String,
    /// Demo size: small or full.
    #[arg(long, default_value = "full")]
    pub size: String,
    /// Random frames per trial.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Bones, comma separated, or all.
    #[arg(long, default_value = "all")]
    pub bones: String,
    /// automatic, assisted or both.
    #[arg(long, default_value = "both")]
    pub mode: String,
    /// How far each click is off the bone's projected centroid (px of a 1024 px wide image;
    /// scaled with the demo's width, so the same millimetres at either size).
    #[arg(long, default_value_t = 15.0)]
    pub click_px: f64,
    /// Seed of the frames, the clicks and the search.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Search options (JSON object of `InitOptions` fields, e.g. `{"refine": 6}`).
    #[arg(long)]
    pub options: Option<String>,
    /// Registration settings (JSON), as for `track`.
    #[arg(long)]
    pub settings: Option<String>,
    /// Print JSON (every search, then the table's rows).
    #[arg(long)]
    pub json: bool,
}

/// What the single-frame demo benchmarks (`bench capture`, `bench scan`) share.
#[derive(Debug, clap::Args)]
pub struct DemoFrameArgs {
    /// A demo study (it needs `truth.csv` beside it).
    pub study: PathBuf,
    /// Bone.
    #[arg(long, default_value = "radius")]
    pub bone: String,
    /// Frame.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Model the study's other bones in every view: `--others` (or `--others truth`) at
    /// their true poses and true LAT delays (taken from the truth; tracking models them at
    /// its own results for them, errors included); `--others registered` where each one's own
    /// registration from its truth puts it (where a miscalibrated study's cameras see it).
    /// Default: the bone alone in the DRRs.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "truth")]
    pub others: Option<OthersAt>,
    /// How registration runs.
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Where `--others` puts the other bones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OthersAt {
    /// At their true poses.
    Truth,
    /// Where their own registrations from the truth put them.
    Registered,
}

/// The arguments of `biplane bench drr`.
#[derive(Debug, clap::Args)]
pub struct BenchDrr {
    /// Study to use, study.json or Autoscoper .cfg (default: the cached small
    /// phantom-rotation demo, made if missing); its bone is posed by the demo truth at frame
    /// 0 when there is one, else with its centroid at the isocentre.
    #[arg(long)]
    pub study: Option<PathBuf>,
    /// Bone to render.
    #[arg(long, default_value = "radius")]
    pub bone: String,
    /// Renderers to time: auto (the CPU, and the GPU when wgpu finds an adapter), cpu or gpu.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane bench capture`.
#[derive(Debug, clap::Args)]
pub struct Capture {
    /// The demo frame.
    #[command(flatten)]
    pub demo: DemoFrameArgs,
    /// How each trial starts: perturb (the truth moved by each size, then the first-frame
    /// registration), auto (the first-pose search from nothing, as `biplane init` without
    /// clicks) or assisted (the search from one click per view at the bone's projected true
    /// centroid moved by each size in px of a 1024 px wide view, in a seeded direction).
    #[arg(long, value_enum, default_value_t = CaptureInit::Perturb)]
    pub init: CaptureInit,
    /// Sizes, comma-separated: start perturbations in deg and mm alike (default
    /// 2,4,6,8,10), or click offsets in px for --init assisted (default 0,15,30,60); not
    /// used with --init auto.
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<f64>,
    /// Search options for --init auto or assisted (JSON object of `InitOptions` fields, as
    /// `biplane init --options`).
    #[arg(long)]
    pub options: Option<String>,
    /// Trials per size (at least one), with seeds 1 to this.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub trials: u64,
    /// The seeds to run instead of 1 to --trials, comma-separated (a missed trial again).
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
}

/// How `bench capture` starts each trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CaptureInit {
    /// From the truth moved by each size, registered.
    Perturb,
    /// The first-pose search from nothing.
    Auto,
    /// The first-pose search from a click per view.
    Assisted,
}

/// The arguments of `biplane bench scan`.
#[derive(Debug, clap::Args)]
pub struct Scan {
    /// The demo frame.
    #[command(flatten)]
    pub demo: DemoFrameArgs,
    /// Step along each cut (deg and mm).
    #[arg(long, default_value_t = 0.5)]
    pub step: f64,
    /// Pyramid level (0 = full resolution). Default: the settings' finest level.
    #[arg(long)]
    pub level: Option<u32>,
    /// Start the registration from the truth turned this much about the long axis (deg),
    /// as a tracked frame starts from a prediction off by its error.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub start_turn: f64,
}

/// The arguments of `biplane bench accuracy`.
#[derive(Debug, clap::Args)]
pub struct BenchAccuracy {
    /// Variants: an inclusive range A..B, a comma-separated list, or both (e.g. 1..10,
    /// 0,3,5 or 0,4..6); 0 is the standard demo (see docs/DEMO_VARIANTS.md).
    #[arg(long, default_value = "1..10")]
    pub variants: String,
    /// Vary only one factor group of each variant, the others nominal (one step of a
    /// one-factor-at-a-time sweep): anatomy, geometry, calibration, timing, noise or
    /// pincushion.
    #[arg(long)]
    pub only: Option<String>,
    /// phantom-rotation, plri-dislocation, or all (both, each on every variant).
    #[arg(long, default_value = "all")]
    pub trial: String,
    /// Frames tracked, an inclusive range A..B (the start pose is perturbed at A; the demo
    /// is filmed only up to B). Default: every frame of the trial at --size.
    #[arg(long)]
    pub frames: Option<String>,
    /// small (256 px, the first 25 frames) or full (1024 px, the whole trial).
    #[arg(long, default_value = "full")]
    pub size: String,
    /// Bones, comma-separated, tracked together as `track --bones` does.
    #[arg(long, default_value = "radius,ulna")]
    pub bones: String,
    /// Seed of the start perturbations (bone k of --bones draws from seed + k); the demos
    /// themselves are seed 1's.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How registration runs (the same for every variant).
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Also smooth each variant's tracked poses (`biplane smooth` with its defaults) and
    /// report the smoothed poses' errors, and how well their SDs cover them, beside the
    /// tracked ones.
    #[arg(long)]
    pub smooth: bool,
    /// Keep each variant's pose CSVs in this folder (`TRIAL-variantN.csv`, and
    /// `TRIAL-variantN.smoothed.csv` with --smooth), for `biplane validate` or `smooth`
    /// later.
    #[arg(long, value_name = "DIR")]
    pub keep_poses: Option<PathBuf>,
    /// Print JSON: the rows (each with its variant's true factors), the summary and the
    /// options used.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `biplane bench calibrate`.
#[derive(Debug, clap::Args)]
pub struct BenchCalibrate {
    /// Noise draws per view.
    #[arg(long, default_value_t = 30)]
    pub draws: usize,
    /// Click noise: Gaussian standard deviation per axis (px).
    #[arg(long, default_value_t = 0.5)]
    pub noise_px: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 22)]
    pub seed: u64,
    /// Print JSON (every draw too).
    #[arg(long)]
    pub json: bool,
}
