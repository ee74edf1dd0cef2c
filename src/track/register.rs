//! Single-frame 2D-3D registration: CMA-ES over the six pose parameters, coarse to fine over
//! the image pyramid, with optional restarts for first frames and lost tracks.

use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};

use crate::drr::{BoneModel, DrrRenderer};
use crate::metric::Similarity;
use crate::model::Pose;
use crate::optim::{CmaOptions, PoseParameters, StopCriteria, StopReason, minimize};

use super::TrackError;
use super::axis_polish::{Polished, polish_about_axis};
use super::long_axis_lock::LongAxisLock;
use super::objective::{Objective, ViewFrame};

/// Settings of one registration (stored with the study/project; all angles deg, lengths mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegistrationSettings {
    /// Similarity measure.
    pub similarity: Similarity,
    /// Pyramid levels, coarse to fine (0 = full resolution).
    pub levels: Vec<u32>,
    /// Initial CMA-ES step at the first level (deg and mm alike).
    pub sigma: f64,
    /// Factor applied to the step at each finer level.
    pub sigma_decay: f64,
    /// Search box half-width around the start (deg and mm).
    pub bound: f64,
    /// Population size; `None` for the CMA-ES default (10 for six parameters).
    pub population: Option<usize>,
    /// Most generations per level.
    pub max_generations: usize,
    /// Stop the finest level when the search spread falls below this (deg / mm); each coarser
    /// level stops at twice the spread of the next finer one.
    pub tol_x: f64,
    /// Stop a level when the best cost of the last ten generations varies less than this.
    pub tol_fun: f64,
    /// ROI margin around the projected bone box (full-resolution px).
    pub roi_margin_px: f64,
    /// Extra runs of the first level from the start with other seeds; each run's result and
    /// the start are refined through the finer levels and the best at the finest is kept.
    pub restarts: usize,
    /// Seed of the first run; restart `k` uses `seed + k`.
    pub seed: u64,
    /// How the three rotation parameters are scaled (see [`RotationUnits`]).
    pub rotation_units: RotationUnits,
    /// Tracking only: where each frame's search starts (see [`FrameStart`]).
    pub start: FrameStart,
    /// Tracking only: where the later views' exposure lag comes from (see [`LagSource`]).
    pub lag_from: LagSource,
    /// Half-width (deg) of the final 1-D search of the turn about the bone's long axis at
    /// the end ([`super::axis_polish`]); 0 turns it off.
    pub axis_polish_deg: f64,
    /// Pyramid level of that polish; `None` for one level finer than the search's finest
    /// (full resolution stays full): the finer image sees the weak turn more sharply, at a
    /// few times the cost of the polish's ~15 evaluations (full demo, frames 5-10: ulna
    /// 0.2-0.3 deg against 0.5-1.0 at the search's own level).
    pub axis_polish_level: Option<u32>,
    /// Tracking only: start each level's search in a frame with the shape its search
    /// distribution had at the end of the same level in the bone's last converged frame (CMA-ES
    /// warm start), so the search need not learn again how weakly the cost holds the turn
    /// about a long bone's axis.
    pub warm_start: bool,
    /// Most generations of a CMA-ES search at the polish's level after the polish, from the
    /// polished pose with the first step decayed twice (within four steps; 0.45 for the
    /// first-frame step 5),
    /// followed by a second polish: the search settles the other five parameters to the turn
    /// the polish chose (a search that ended several degrees off in that turn leaves them
    /// placed for the wrong one), the second polish pins the turn down again (CMA-ES alone
    /// lets it drift along the flat valley: the settle without it left the demo radius up to
    /// 2.2 deg off where the polish alone left 0.54). 0 turns it off ([`Default`]); the
    /// tracking defaults ([`Self::for_image_width`]) use 10, the first-frame settings
    /// ([`Self::wide`]) 25.
    pub settle_generations: usize,
    /// Tracking only: how many frames after a bone's first result are polished and settled
    /// at full resolution, as the first frame is (the rest of their search as in any frame):
    /// the frames before a motion history exists, whose errors the velocity prediction
    /// carries on. 0 treats them as every later frame ([`Default`]); the tracking defaults
    /// ([`Self::for_image_width`]) use 3: on the tuning variants 1-5 of both demo trials
    /// (full size, frames 0-9; `docs/MEASUREMENTS.md`, session 31) it removed every frame
    /// error of 1 deg or more (eight, all in frames 1-4, up to 2.4 deg; now none above 0.97)
    /// and moved the radius's median rotation MAE from 0.457 to 0.395 deg (phantom-rotation)
    /// and 0.515 to 0.454 (plri-dislocation), the ulna's from 0.362 to 0.378 and 0.325 to
    /// 0.296. Views narrower than 1024 px polish at full resolution anyway and are unchanged.
    pub early_full_resolution_frames: usize,
    /// Tracking only: the first (coarsest) level's search leaves the turn about the bone's
    /// long axis where its start has it, and the finer levels and the polish find it. A
    /// coarse image barely sees that turn: a search free in it drifts along the flat valley
    /// and carries the other five parameters along (`docs/MEASUREMENTS.md`, session 32).
    /// First frames and retries ([`Self::wide`]) search it freely. Off by default: on the
    /// tuning variants it took the radius's mean rotation MAE from 0.43 to 0.39 deg
    /// (phantom-rotation) and 0.48 to 0.42 (plri-dislocation), but the ulna's stayed at 0.37
    /// and rose from 0.37 to 0.40, and one dislocation frame's radius from 0.80 to 0.94 deg.
    pub lock_long_axis_first_level: bool,
    /// Tracking and `register`: estimate each result's standard deviation per degree of
    /// freedom ([`super::uncertainty`]; 43 evaluations at the polish's level).
    pub uncertainty: bool,
    /// Tracking only: a converged frame whose rotation about a principal axis has a standard
    /// deviation above this (deg) is suspect.
    pub suspect_sd_deg: f64,
    /// Tracking only: a converged frame whose translation along a principal axis has a
    /// standard deviation above this (mm) is suspect.
    pub suspect_sd_mm: f64,
}

/// Where tracking starts the search in a frame once the bone's velocity is known (the
/// velocity compensates the later views' exposure delay in every case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStart {
    /// The last good pose.
    LastPose,
    /// The constant-velocity prediction from the last two good poses.
    Extrapolate,
    /// Whichever of the two scores better at the coarsest level (two evaluations): the
    /// prediction keeps up with a steady turn that the cost barely pulls along (a bone
    /// turning about its own axis), the last pose guards against a velocity that was wrong.
    BetterOfBoth,
}

/// Where tracking takes the bone's motion between the views' exposures from, once the bone
/// has a good pose in an earlier frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LagSource {
    /// The velocity of the last two good frames, fixed for the whole search.
    History,
    /// The velocity from the last good frame to each candidate pose
    /// ([`super::ExposureLag::Implied`]).
    Candidate,
}

impl Default for RegistrationSettings {
    fn default() -> Self {
        Self {
            similarity: Similarity::GradientCorrelation,
            levels: vec![2, 1],
            sigma: 2.0,
            sigma_decay: 0.3,
            bound: 20.0,
            population: None,
            max_generations: 60,
            tol_x: 0.005,
            tol_fun: 1e-7,
            roi_margin_px: 24.0,
            restarts: 0,
            seed: 1,
            start: FrameStart::BetterOfBoth,
            lag_from: LagSource::Candidate,
            rotation_units: RotationUnits::Degrees,
            axis_polish_deg: 6.0,
            axis_polish_level: None,
            warm_start: true,
            settle_generations: 0,
            early_full_resolution_frames: 0,
            lock_long_axis_first_level: false,
            uncertainty: true,
            suspect_sd_deg: 1.0,
            suspect_sd_mm: 1.0,
        }
    }
}

/// Units of the rotation parameters the optimiser searches (its step `sigma`, `bound` and
/// `tol_x` are in these units).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationUnits {
    /// Degrees about the lab axes through the bone centroid.
    Degrees,
    /// About the bone's principal axes, one unit moving its voxels by 1 mm RMS (several
    /// degrees about a long bone's own axis, under one degree across it).
    BoneMillimetres,
}

impl RegistrationSettings {
    /// The settings for images `width` pixels wide, as measured on the 1024 px demo: the
    /// finest pyramid level keeps at least 256 pixels across (full resolution below that) and
    /// one coarser level starts the search, each level stops after 15 generations or when its
    /// best cost has moved less than 2e-4 over ten (both levels ran to the cap every frame).
    /// With the warm start and the settle search, 15 are as accurate as 25 (full demo frames
    /// 0-49, perturbed start seed 1: radius 0.28 against 0.27 deg, ulna 0.15 against 0.16) in
    /// 390 instead of 570 evaluations, 10 are not (radius 0.31); level 1 as the finest
    /// renders four times the rays per evaluation. The finest level alone takes half the evaluations but follows
    /// fast motion less well (the radial head's dislocation on the plri demo: radius 2.1 deg
    /// at worst mid-jump against 0.7). A settle search of ten generations after the polish
    /// (~100 evaluations at the polish's level: 2.2-2.5 times the time per bone-frame) took
    /// the full demo's radius from 0.31 to 0.27 deg and the ulna from 0.22 to 0.13 mm over
    /// its 125 frames.
    pub fn for_image_width(width: u32) -> Self {
        let finest = (width / 256).max(1).ilog2();
        Self {
            levels: vec![finest + 1, finest],
            max_generations: 15,
            tol_fun: 2e-4,
            settle_generations: 10,
            early_full_resolution_frames: 3,
            ..Self::default()
        }
    }

    /// `base` with the fields that the JSON object `json` names replaced by its values (a
    /// settings file that gives one field keeps the rest of `base`, e.g. the defaults for
    /// the study's image width, not those of [`Default`]).
    pub fn from_json_over(json: &str, base: &Self) -> Result<Self, serde_json::Error> {
        let given: serde_json::Map<String, serde_json::Value> = serde_json::from_str(json)?;
        let mut merged = match serde_json::to_value(base)? {
            serde_json::Value::Object(fields) => fields,
            _ => serde_json::Map::new(),
        };
        merged.extend(given);
        serde_json::from_value(serde_json::Value::Object(merged))
    }

    /// What is wrong with these settings for views of `width` x `height` px, if anything:
    /// levels must be given, each leaving at least [`MIN_LEVEL_PX`] px across, and the polish
    /// level among the pyramid's; steps, bounds and tolerances positive and finite; a
    /// population of at least 4 and at least one generation.
    pub fn problem(&self, width: u32, height: u32) -> Option<String> {
        let smallest = width.min(height);
        let coarsest = (smallest / MIN_LEVEL_PX).max(1).ilog2();
        let Some(&deepest) = self.levels.iter().max() else {
            return Some("levels is empty: give at least one pyramid level".into());
        };
        if deepest > coarsest {
            return Some(format!(
                "level {deepest} is too coarse for {width} x {height} px views: levels 0 to \
                 {coarsest} leave at least {MIN_LEVEL_PX} px"
            ));
        }
        if let Some(l) = self.axis_polish_level.filter(|&l| l > deepest) {
            return Some(format!(
                "axis_polish_level {l} is coarser than the coarsest search level {deepest}"
            ));
        }
        let positive = [
            ("sigma", self.sigma),
            ("sigma_decay", self.sigma_decay),
            ("bound", self.bound),
            ("tol_x", self.tol_x),
            ("suspect_sd_deg", self.suspect_sd_deg),
            ("suspect_sd_mm", self.suspect_sd_mm),
        ];
        let non_negative = [
            ("tol_fun", self.tol_fun),
            ("roi_margin_px", self.roi_margin_px),
            ("axis_polish_deg", self.axis_polish_deg),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Some(format!("{name} must be a positive number, not {v}"));
            }
        }
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Some(format!("{name} must be a number >= 0, not {v}"));
            }
        }
        if self.population.is_some_and(|p| p < 4) {
            return Some("population must be at least 4".into());
        }
        if self.max_generations == 0 {
            return Some("max_generations must be at least 1".into());
        }
        None
    }

    /// The pyramid level of the long-axis polish: [`Self::axis_polish_level`], else one
    /// finer than the search's finest level (full resolution stays full).
    pub fn polish_level(&self) -> u32 {
        self.axis_polish_level
            .unwrap_or_else(|| self.levels.last().map_or(0, |l| l.saturating_sub(1)))
    }

    /// The settings of a tracked frame after `results` good results of the bone: [`Self::wide`]
    /// for the first (none yet), the polish and settle at full resolution for the next
    /// [`Self::early_full_resolution_frames`], these settings for the rest.
    pub fn for_frame(&self, results: usize) -> Self {
        if results == 0 {
            self.wide()
        } else if results <= self.early_full_resolution_frames {
            Self {
                axis_polish_level: Some(0),
                ..self.clone()
            }
        } else {
            self.clone()
        }
    }

    /// Settings for a first frame or a lost track: a wide initial step, eight restarts, and
    /// the settle search, with the long-axis polish and the settle at full resolution
    /// whatever [`Self::axis_polish_level`] says (each field at least as thorough as given).
    /// Measured on the nine starts 10 deg / 10 mm off that the full demo radius missed with
    /// three restarts and no settle (frame 0, the other bones modelled): the settle search
    /// captured the four that ended within 0.73 deg about the axis, the two more restarts two
    /// of the five that ended in another basin (seven restarts without the settle: six of the
    /// nine). Session 18, the five of 100 that five restarts and the polish one level finer
    /// than the search missed: three more restarts captured two of the three that ended 15-33
    /// mm off, the full-resolution polish the two that ended 0.50-0.60 deg about the axis.
    pub fn wide(&self) -> Self {
        Self {
            sigma: self.sigma.max(5.0),
            bound: self.bound.max(25.0),
            restarts: self.restarts.max(8),
            axis_polish_level: Some(0),
            max_generations: self.max_generations.max(100),
            settle_generations: self.settle_generations.max(25),
            lock_long_axis_first_level: false,
            ..self.clone()
        }
    }
}

/// The fewest pixels across that the coarsest pyramid level of a search may leave
/// ([`RegistrationSettings::problem`]).
pub const MIN_LEVEL_PX: u32 = 16;

/// The outcome of a registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Best pose (CT -> lab).
    pub pose: Pose,
    /// Its cost at the finest level (the polish's level when it ran): sum over views of
    /// `1 - similarity`.
    pub cost: f64,
    /// Number of views that took part at the finest level.
    pub views: usize,
    /// Objective evaluations over all levels and restarts.
    pub evaluations: usize,
    /// Whether a cancel request ended it early.
    pub cancelled: bool,
    /// Whether the final polish about the long axis found its minimum at the end of its
    /// search: the turn about the axis is not pinned down (see
    /// [`super::axis_polish::Polished::unresolved`]).
    pub axis_unresolved: bool,
    /// The search distribution's final shape at each pyramid level of the run that gave
    /// `pose` (with restarts: the winning candidate's run and refinement; none for the start
    /// itself), for a warm start of the next frame ([`register_warm`]).
    pub shapes: Vec<LevelShape>,
}

/// The final shape of a search distribution at one pyramid level (a 6 x 6 covariance of trace
/// 6, row-major; [`crate::optim::Minimum::shape`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LevelShape {
    /// The pyramid level searched.
    pub level: u32,
    /// The shape.
    pub shape: Vec<f64>,
}

/// Registers `model` to `views` starting from `start`. `on_generation` receives the best cost
/// so far after every generation; `cancel` ends the run within one generation.
///
/// With restarts, the coarsest level's best result of every run, and the start itself, are
/// each refined through the finer levels and judged on one common region of interest at the
/// finest level: a coarse image can prefer a wrong turn about a slender bone's axis that the
/// fine image rejects.
pub fn register(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    start: Pose,
    settings: &RegistrationSettings,
    cancel: Option<&AtomicBool>,
    on_generation: &mut dyn FnMut(f64),
) -> Result<Registration, TrackError> {
    register_warm(
        model,
        renderer,
        views,
        start,
        settings,
        &[],
        cancel,
        on_generation,
    )
}

/// [`register`] with each level's search starting from the shape `shapes` (an earlier
/// [`Registration::shapes`]) holds for that level, where it holds one (an earlier search of
/// other levels leaves the rest cold).
#[allow(clippy::too_many_arguments)]
pub fn register_warm(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    start: Pose,
    settings: &RegistrationSettings,
    shapes: &[LevelShape],
    cancel: Option<&AtomicBool>,
    on_generation: &mut dyn FnMut(f64),
) -> Result<Registration, TrackError> {
    let levels = if settings.levels.is_empty() {
        vec![0]
    } else {
        settings.levels.clone()
    };
    let mut search = Search {
        model,
        renderer,
        views,
        settings,
        levels: &levels,
        cancel,
        on_generation,
        evaluations: 0,
        prior: shapes,
        shapes: Vec::new(),
    };
    let first_stage = search.stage(0, settings.sigma);
    let first = search.level(&first_stage, start, 1 + settings.restarts)?;
    let mut candidates = first.candidates;
    if first.cancelled {
        let best = candidates.swap_remove(0);
        search.shapes = best.shapes;
        return Ok(search.finish(best.pose, best.cost, first.views, true));
    }
    if levels.len() == 1 {
        let best = candidates.swap_remove(0);
        search.shapes = best.shapes;
        return search.polish(best.pose, best.cost, first.views);
    }
    if settings.restarts > 0 {
        candidates.push(Candidate {
            pose: start,
            cost: f64::INFINITY,
            shapes: Vec::new(),
        });
    }
    let mut finals = Vec::new();
    let mut view_count = first.views;
    for mut candidate in candidates {
        let mut sigma = settings.sigma;
        for li in 1..levels.len() {
            sigma *= settings.sigma_decay;
            let stage = search.stage(li, sigma);
            let mut outcome = search.level(&stage, candidate.pose, 1)?;
            let refined = outcome.candidates.swap_remove(0);
            candidate.pose = refined.pose;
            candidate.cost = refined.cost;
            candidate.shapes.extend(refined.shapes);
            view_count = outcome.views;
            if outcome.cancelled {
                search.shapes = candidate.shapes;
                return Ok(search.finish(candidate.pose, candidate.cost, view_count, true));
            }
        }
        finals.push(candidate);
    }
    if finals.len() > 1 {
        // Judge every refined candidate on the same pixels: the ROI at the start pose.
        let finest = levels[levels.len() - 1];
        let mut judge =
            search.objective(PoseParameters::new(start, model.centroid_ct()), finest)?;
        let poses: Vec<Pose> = finals.iter().map(|f| f.pose).collect();
        let costs = judge.pose_costs(&poses)?;
        search.evaluations += poses.len();
        for (f, cost) in finals.iter_mut().zip(costs) {
            f.cost = cost;
        }
        view_count = judge.view_count();
    }
    let Some(best) = finals.into_iter().min_by(|a, b| a.cost.total_cmp(&b.cost)) else {
        return search.polish(start, f64::INFINITY, view_count);
    };
    search.shapes = best.shapes;
    search.polish(best.pose, best.cost, view_count)
}

/// The long-axis polish of `settings` ([`RegistrationSettings::axis_polish_deg`] either side
/// of `pose`, at [`RegistrationSettings::polish_level`]) of `model` in `views`; `None` when
/// it is off or the bone has no principal axes.
pub fn polish_long_axis(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    pose: Pose,
    settings: &RegistrationSettings,
) -> Result<Option<Polished>, TrackError> {
    let half_width = settings.axis_polish_deg;
    let Some(axes) = model.principal_axes().filter(|_| half_width > 0.0) else {
        return Ok(None);
    };
    let mut objective = Objective::new(
        model,
        renderer,
        views,
        PoseParameters::new(pose, model.centroid_ct()),
        settings.polish_level(),
        settings.similarity,
        settings.roi_margin_px,
    )?;
    polish_about_axis(&mut objective, pose.rotation * axes.axes[0], half_width).map(Some)
}

/// One result of the search so far: its pose, cost, and the final shape of the search
/// distribution at each level it went through.
struct Candidate {
    pose: Pose,
    cost: f64,
    shapes: Vec<LevelShape>,
}

/// Where and how one CMA-ES search of a registration runs.
struct Stage {
    /// Pyramid level.
    level: u32,
    /// Initial step.
    sigma: f64,
    /// Search box half-width around its start.
    bound: f64,
    /// When it stops.
    stop: StopCriteria,
    /// Whether the turn about the bone's long axis stays at its start's
    /// ([`RegistrationSettings::lock_long_axis_first_level`], [`LongAxisLock`]).
    lock_long_axis: bool,
}

/// What one level of the search left: its runs' results, best first.
struct LevelOutcome {
    candidates: Vec<Candidate>,
    views: usize,
    cancelled: bool,
}

/// The state shared by the levels of one registration.
struct Search<'a, 'v> {
    model: &'a BoneModel,
    renderer: &'a dyn DrrRenderer,
    views: &'a [ViewFrame<'v>],
    settings: &'a RegistrationSettings,
    levels: &'a [u32],
    cancel: Option<&'a AtomicBool>,
    on_generation: &'a mut dyn FnMut(f64),
    evaluations: usize,
    /// Starting shapes of the search distribution, by level (levels without one start cold).
    prior: &'a [LevelShape],
    /// The final shape of each level's search that led to the result (set before it is
    /// finished).
    shapes: Vec<LevelShape>,
}

impl<'a> Search<'a, '_> {
    /// The search at level index `li` of the pyramid with step `sigma`: the first level
    /// within the settings' bound of its start, finer ones within four steps; each level's
    /// spread tolerance twice that of the next finer one.
    fn stage(&self, li: usize, sigma: f64) -> Stage {
        let settings = self.settings;
        let coarser = (self.levels.len() - 1 - li) as i32;
        Stage {
            level: self.levels[li],
            sigma,
            bound: if li == 0 {
                settings.bound
            } else {
                (sigma * 4.0).max(1.0)
            },
            stop: StopCriteria {
                max_generations: settings.max_generations,
                tol_x: settings.tol_x * 2f64.powi(coarser),
                tol_fun: settings.tol_fun,
            },
            lock_long_axis: li == 0 && settings.lock_long_axis_first_level,
        }
    }

    /// The settle search after the polish ([`RegistrationSettings::settle_generations`]): at
    /// the polish's level with the first level's step decayed twice (that of a third level
    /// after the usual two), within four steps; `None` when it is off.
    fn settle_stage(&self) -> Option<Stage> {
        let settings = self.settings;
        if settings.settle_generations == 0 {
            return None;
        }
        let sigma = settings.sigma * settings.sigma_decay.powi(2);
        Some(Stage {
            level: settings.polish_level(),
            sigma,
            bound: (sigma * 4.0).max(1.0),
            stop: StopCriteria {
                max_generations: settings.settle_generations,
                tol_x: settings.tol_x,
                tol_fun: settings.tol_fun,
            },
            lock_long_axis: false,
        })
    }

    /// Runs CMA-ES `runs` times (seeds `seed + k`) as `stage` says from `pose`; a cancelled
    /// run ends the level.
    fn level(
        &mut self,
        stage: &Stage,
        pose: Pose,
        runs: usize,
    ) -> Result<LevelOutcome, TrackError> {
        let settings = self.settings;
        let params = match (settings.rotation_units, self.model.principal_axes()) {
            (RotationUnits::BoneMillimetres, Some(axes)) => {
                PoseParameters::bone_scaled(pose, self.model.centroid_ct(), axes)
            }
            _ => PoseParameters::new(pose, self.model.centroid_ct()),
        };
        let (level, bound, sigma, stop) = (stage.level, stage.bound, stage.sigma, &stage.stop);
        let long_axis = self.model.principal_axes().filter(|_| stage.lock_long_axis);
        let lock = LongAxisLock::new(
            long_axis.map(|axes| params.start.rotation * axes.axes[0]),
            &params,
        );
        let mut objective = self.objective(params, level)?;
        let mut candidates = Vec::new();
        let mut cancelled = false;
        for run in 0..runs {
            let options = CmaOptions {
                population: settings.population,
                seed: settings.seed.wrapping_add(run as u64),
                lower: vec![-bound; 6],
                upper: vec![bound; 6],
                shape: self
                    .prior
                    .iter()
                    .find(|s| s.level == level)
                    .map(|s| s.shape.clone()),
            };
            let mut failure = None;
            let mut best_so_far = f64::INFINITY;
            let on_generation = &mut *self.on_generation;
            let result = minimize(
                |population| match objective.costs(&lock.apply_all(population)) {
                    Ok(costs) => {
                        best_so_far = costs.iter().copied().fold(best_so_far, f64::min);
                        on_generation(best_so_far);
                        costs
                    }
                    Err(e) => {
                        failure.get_or_insert(e);
                        vec![f64::INFINITY; population.len()]
                    }
                },
                &[0.0; 6],
                sigma,
                &options,
                stop,
                self.cancel,
            );
            if let Some(e) = failure {
                return Err(e);
            }
            self.evaluations += result.evaluations;
            candidates.push(Candidate {
                pose: objective.params().pose(&lock.apply(&result.point)),
                cost: result.value,
                shapes: vec![LevelShape {
                    level,
                    shape: result.shape,
                }],
            });
            if result.reason == StopReason::Cancelled {
                cancelled = true;
                break;
            }
        }
        candidates.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        Ok(LevelOutcome {
            candidates,
            views: objective.view_count(),
            cancelled,
        })
    }

    /// The outcome after the long-axis polish and the settle search (when they are on and
    /// the bone has principal axes); `cost` is that of `pose` before them.
    fn polish(mut self, pose: Pose, cost: f64, views: usize) -> Result<Registration, TrackError> {
        let polished =
            polish_long_axis(self.model, self.renderer, self.views, pose, self.settings)?;
        let Some(polished) = polished else {
            return Ok(self.finish(pose, cost, views, false));
        };
        self.evaluations += polished.evaluations;
        let Some(stage) = self.settle_stage() else {
            return Ok(Registration {
                axis_unresolved: polished.unresolved,
                ..self.finish(polished.pose, polished.cost, polished.views, false)
            });
        };
        let mut outcome = self.level(&stage, polished.pose, 1)?;
        let settled = outcome.candidates.swap_remove(0);
        self.shapes.extend(settled.shapes);
        if outcome.cancelled {
            return Ok(self.finish(settled.pose, settled.cost, outcome.views, true));
        }
        let repolished = polish_long_axis(
            self.model,
            self.renderer,
            self.views,
            settled.pose,
            self.settings,
        )?;
        let Some(repolished) = repolished else {
            return Ok(self.finish(settled.pose, settled.cost, outcome.views, false));
        };
        self.evaluations += repolished.evaluations;
        Ok(Registration {
            axis_unresolved: repolished.unresolved,
            ..self.finish(repolished.pose, repolished.cost, repolished.views, false)
        })
    }

    /// The objective of this registration at pyramid `level` with parameters `params`.
    fn objective(&self, params: PoseParameters, level: u32) -> Result<Objective<'a>, TrackError> {
        Objective::new(
            self.model,
            self.renderer,
            self.views,
            params,
            level,
            self.settings.similarity,
            self.settings.roi_margin_px,
        )
    }

    /// The registration's outcome.
    fn finish(&self, pose: Pose, cost: f64, views: usize, cancelled: bool) -> Registration {
        Registration {
            pose,
            cost,
            views,
            evaluations: self.evaluations,
            cancelled,
            axis_unresolved: false,
            shapes: self.shapes.clone(),
        }
    }
}
