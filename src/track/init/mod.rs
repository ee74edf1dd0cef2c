//! Finding a bone's pose in one frame from the study alone, or helped by clicks (`biplane
//! init`): the first pose of a track without a hand alignment. Three stages, coarse to fine:
//!
//! 1. **Exhaustive search** at a coarse pyramid level (about 64 px across): the bone's long
//!    axis turned onto each direction of a lattice on the sphere, times turns about it
//!    ([`orientations`]); for each orientation one DRR per view with the centroid at the
//!    centre of the region the views share, correlated (gradient correlation) with the X-ray at
//!    every placement ([`template_match`]); the score of a centroid position is the lowest over
//!    the views of the map at its projections, over a lattice of positions every view sees
//!    ([`region`]), so position and orientation are searched together and consistently with
//!    the epipolar geometry. Clicks narrow the lattice (one click per view: a ball around the
//!    triangulated point) and the directions (two clicks per view along the long axis: a cone
//!    around the triangulated axis).
//! 2. The best distinct results (apart by 15 deg or 10 mm) are each refined by a short CMA-ES
//!    at the search level with the real objective (other bones modelled as given), the best
//!    distinct of those by another one level finer.
//! 3. The best distinct refined poses get the study's registration (its levels, polish and
//!    settle search); they are reported best first with their costs, and the margin between
//!    the two best distinct ones tells an ambiguous result.
//!
//! Deterministic for a seed (the search is exhaustive; the CMA-ES runs are seeded).

pub mod orientations;
pub mod region;
pub mod run;
pub mod side_by_side;
pub mod template_match;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use self::orientations::{directions_for_cone, orientations, sphere_directions, within_cone};
use self::region::{Lattice, SeenBy, isocentre, lattice, pixel_mm_at, shared_radius_mm};
use self::template_match::SearchImage;
use super::objective::costs_on_first_roi;
use super::{RegistrationSettings, TrackError, ViewFrame, register};
use crate::drr::{BoneModel, DrrBatch, DrrRenderer, DrrRequest, MAX_LEVEL, default_roi};
use crate::model::Pose;
use crate::rsa::triangulate;

/// How the search is run (angles deg, lengths mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitOptions {
    /// Long-axis directions over the whole sphere, without an axis click.
    pub directions: usize,
    /// Directions within the cone around a clicked axis, in each sense.
    pub cone_directions: usize,
    /// Turns about the long axis tried for each direction.
    pub rolls: usize,
    /// Best distinct results of the exhaustive search given a short CMA-ES at its level.
    pub screen: usize,
    /// Best distinct results of those given a short CMA-ES one level finer.
    pub refine: usize,
    /// Best distinct refined poses given the study's registration, and reported.
    pub candidates: usize,
    /// Restarts of each of those registrations.
    pub final_restarts: usize,
    /// Seed of the CMA-ES runs.
    pub seed: u64,
    /// Radius of the ball of centroid positions around a triangulated click.
    pub click_radius_mm: f64,
    /// Half-angle of the cone of long-axis directions around a clicked axis.
    pub axis_cone_deg: f64,
    /// The exhaustive search's level is the coarsest that leaves at least this many px across
    /// ([`search_level`]; 48 or more: a larger value searches finer).
    pub search_px: u32,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            directions: 160,
            cone_directions: 24,
            rolls: 8,
            screen: 40,
            refine: 40,
            candidates: 3,
            final_restarts: 0,
            seed: 1,
            click_radius_mm: 15.0,
            axis_cone_deg: 20.0,
            search_px: MIN_SEARCH_PX,
        }
    }
}

/// Clicks on the bone (full-resolution px), per view in the study's view order: none in every
/// view (automatic), one in each of the first two views (the bone's centre, roughly) or two
/// in each (two points along its long axis, in the same order in both views).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Clicks {
    /// The clicks of each view.
    pub per_view: Vec<Vec<DVec2>>,
}

impl Clicks {
    /// Whether no view has a click.
    pub fn is_empty(&self) -> bool {
        self.per_view.iter().all(Vec::is_empty)
    }
}

/// One found pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The pose (CT -> lab).
    pub pose: Pose,
    /// Its cost after the full registration (sum over views of 1 - similarity, on its own
    /// region of interest).
    pub cost: f64,
    /// Seconds of its full registration.
    pub seconds: f64,
}

/// The outcome of a search for one bone.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// Distinct poses (more than [`DISTINCT_DEG`] or [`DISTINCT_MM`] apart), lowest cost
    /// first.
    pub candidates: Vec<Candidate>,
    /// Cost of the second candidate less the best's after the study's registration (before the
    /// best's first-frame registration); `None` with one candidate.
    pub margin: Option<f64>,
    /// Seconds of the whole search.
    pub seconds: f64,
    /// Seconds of the exhaustive search (stage 1) and of the short refinements (stage 2).
    pub stage_seconds: [f64; 2],
    /// Orientations times positions scored in stage 1.
    pub poses_scored: usize,
    /// What each stage kept, best first: `exhaustive` (each orientation's best placement),
    /// `screened` and `refined` (the two rounds of short searches), `registered` (the
    /// finalists' registrations), to tell where a search lost a known pose
    /// ([`stage_errors`]).
    pub stages: Vec<(&'static str, Vec<Pose>)>,
}

/// How near a stage's kept poses came to a known pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageError {
    /// The stage ([`Found::stages`]).
    pub stage: String,
    /// Poses it kept.
    pub kept: usize,
    /// Rank (1 = best) of the kept pose nearest the known one in rotation.
    pub nearest_rank: usize,
    /// That pose's rotation (deg) and centroid distance (mm) from the known one.
    pub nearest: [f64; 2],
}

/// For each stage of `found`, the kept pose nearest `truth` in rotation (centroid `c`, CT).
pub fn stage_errors(found: &Found, truth: &Pose, c: DVec3) -> Vec<StageError> {
    found
        .stages
        .iter()
        .filter_map(|(stage, poses)| {
            let error = |p: &Pose| {
                [
                    truth.rotation_angle_to_deg(p),
                    (truth.apply(c) - p.apply(c)).length(),
                ]
            };
            let (rank, nearest) = poses
                .iter()
                .map(error)
                .enumerate()
                .min_by(|a, b| a.1[0].total_cmp(&b.1[0]))?;
            Some(StageError {
                stage: (*stage).to_string(),
                kept: poses.len(),
                nearest_rank: rank + 1,
                nearest,
            })
        })
        .collect()
}

/// The poses of `scored` (higher score better), best first.
fn best_first(scored: &[(f64, Pose)]) -> Vec<Pose> {
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
    sorted.into_iter().map(|(_, p)| p).collect()
}

impl Found {
    /// Whether the two best distinct candidates are closer in cost than [`AMBIGUOUS_MARGIN`].
    pub fn ambiguous(&self) -> bool {
        self.margin.is_some_and(|m| m < AMBIGUOUS_MARGIN)
    }
}

/// Final poses closer than this (deg) and [`DISTINCT_MM`] count as one.
pub const DISTINCT_DEG: f64 = 2.0;
/// See [`DISTINCT_DEG`] (mm at the centroid).
pub const DISTINCT_MM: f64 = 2.0;
/// A cost margin under which the best pose is reported as ambiguous: 0.04 is the most two
/// registrations of the real wrist radius that end on the same pose differ by
/// (`assets/wrist/README.md`), so a smaller margin does not tell the two poses apart.
pub const AMBIGUOUS_MARGIN: f64 = 0.04;

/// The fewest px across the exhaustive search's level leaves (64 px of a 1024 px view): the
/// deepest pyramid level a frame is loaded with for the search.
pub const MIN_SEARCH_PX: u32 = 48;

/// The pyramid level of the exhaustive search for views `width` x `height` px: the coarsest
/// that leaves at least `search_px` px across (never fewer than [`MIN_SEARCH_PX`]).
pub fn search_level(width: u32, height: u32, search_px: u32) -> u32 {
    ((width.min(height) / search_px.max(MIN_SEARCH_PX))
        .max(1)
        .ilog2())
    .min(MAX_LEVEL)
}

/// Finds `model`'s pose in the frame of `views` (their images need [`search_level`] + 1
/// pyramid levels, and those of `settings`). `settings` are the study's registration
/// settings, used as they are by the final stage. `progress` receives a stage
/// name and the fraction done. `Ok(None)` when `cancel` was raised.
#[allow(clippy::too_many_arguments)]
pub fn find_pose(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    settings: &RegistrationSettings,
    options: &InitOptions,
    clicks: &Clicks,
    cancel: Option<&AtomicBool>,
    progress: &mut dyn FnMut(&str, f32),
) -> Result<Option<Found>, TrackError> {
    let started = Instant::now();
    let cancelled = || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    if views.len() < 2 {
        return Err(TrackError::Setup(
            "finding a pose needs at least two views".into(),
        ));
    }
    let width = views.iter().map(|v| v.camera.width).min().unwrap_or(0);
    let height = views.iter().map(|v| v.camera.height).min().unwrap_or(0);
    let level = search_level(width, height, options.search_px);
    let seen: Vec<SeenBy<'_>> = views
        .iter()
        .map(|v| SeenBy {
            camera: v.camera,
            fov: v.image.fov,
        })
        .collect();
    let constraint = Constraint::from_clicks(&seen, clicks, options)?;
    let factor = f64::from(1u32 << level);
    let step = seen
        .iter()
        .map(|s| pixel_mm_at(s.camera, constraint.centre, factor))
        .fold(f64::INFINITY, f64::min);
    let grid = lattice(&seen, constraint.centre, constraint.radius_mm, step, 0.0);
    if grid.points.is_empty() {
        return Err(TrackError::Setup(
            "no position of the bone is seen by every view (check the clicks and the cameras)"
                .into(),
        ));
    }
    let long = model.principal_axes().map_or(DVec3::Z, |axes| axes.axes[0]);
    let directions = match constraint.axis {
        None => sphere_directions(options.directions),
        Some(axis) => within_cone(
            &sphere_directions(directions_for_cone(
                options.cone_directions,
                options.axis_cone_deg,
            )),
            axis,
            options.axis_cone_deg,
        ),
    };
    let rotations = orientations(long, &directions, options.rolls.max(1));
    let Some(coarse) = exhaustive(
        model, renderer, views, level, &grid, &rotations, cancel, progress,
    )?
    else {
        return Ok(None);
    };
    let stage1 = started.elapsed().as_secs_f64();
    let c = model.centroid_ct();
    let mut stages = vec![("exhaustive", best_first(&coarse))];
    // Stage 2: a short search of many results at the search level, then of the best of those
    // one level finer.
    let rounds = [
        (options.screen, level, 15.0, 10.0),
        (options.refine, level.saturating_sub(1), 8.0, 6.0),
    ];
    let mut scored = coarse;
    for (round, (&(count, at, deg, mm), stage)) in
        rounds.iter().zip(["screened", "refined"]).enumerate()
    {
        let starts = distinct(scored, count, deg, mm, c);
        let short = short_search(settings, at, options.seed, round == 0);
        scored = Vec::with_capacity(starts.len());
        for (i, start) in starts.iter().enumerate() {
            let done = (round * starts.len() + i) as f32 / (2 * starts.len()) as f32;
            progress("refining", 0.3 + 0.3 * done);
            let reg = register(model, renderer, views, start.1, &short, cancel, &mut |_| {})?;
            if reg.cancelled || cancelled() {
                return Ok(None);
            }
            if constraint.holds(&reg.pose, c) {
                scored.push((-reg.cost, reg.pose));
            }
        }
        if scored.is_empty() {
            return Err(TrackError::Setup(format!(
                "every refined pose left the {:.0} mm around the clicks: are the clicks on the \
                 bone, and on the same point of it in both views?",
                constraint.radius_mm + CLICK_SLACK_MM
            )));
        }
        stages.push((stage, best_first(&scored)));
    }
    let stage2 = started.elapsed().as_secs_f64() - stage1;
    // Each finalist with its twin turned end to end (half a turn about the bone's second
    // principal axis): at the coarse levels the two ends of a long bone look alike.
    let mut finalists = Vec::new();
    for (score, pose) in distinct(scored, options.candidates.max(1), 5.0, 5.0, c) {
        finalists.push((score, pose));
        if let Some(axes) = model.principal_axes() {
            let across = pose.apply_vector(axes.axes[1]);
            let flip = Pose::rotation_about(across, std::f64::consts::PI, pose.apply(c));
            finalists.push((score, flip.then_after(&pose)));
        }
    }
    let full = RegistrationSettings {
        seed: options.seed,
        restarts: options.final_restarts,
        uncertainty: false,
        ..settings.clone()
    };
    let mut finals: Vec<Candidate> = Vec::new();
    for (i, (_, start)) in finalists.iter().enumerate() {
        progress("registering", 0.6 + 0.3 * i as f32 / finalists.len() as f32);
        let t0 = Instant::now();
        let reg = register(model, renderer, views, *start, &full, cancel, &mut |_| {})?;
        if reg.cancelled || cancelled() {
            return Ok(None);
        }
        if !constraint.holds(&reg.pose, c) {
            continue;
        }
        finals.push(Candidate {
            pose: reg.pose,
            cost: reg.cost,
            seconds: t0.elapsed().as_secs_f64(),
        });
    }
    if finals.is_empty() {
        return Err(TrackError::Setup(format!(
            "every registered pose left the {:.0} mm around the clicks: are the clicks on the \
             bone?",
            constraint.radius_mm + CLICK_SLACK_MM
        )));
    }
    finals.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    stages.push(("registered", finals.iter().map(|f| f.pose).collect()));
    let mut candidates: Vec<Candidate> = Vec::new();
    for f in finals {
        let same = candidates
            .iter()
            .any(|k| !apart(&k.pose, &f.pose, c, DISTINCT_DEG, DISTINCT_MM));
        if !same {
            candidates.push(f);
        }
    }
    // The best gets the first-frame registration `register` runs (without its restarts: it
    // starts in the right basin), which settles what the tracking settings leave a few
    // degrees off.
    progress("registering", 0.95);
    let first_frame = RegistrationSettings {
        seed: options.seed,
        restarts: options.final_restarts,
        uncertainty: false,
        ..settings.wide()
    };
    let t0 = Instant::now();
    let best = &mut candidates[0];
    let reg = register(
        model,
        renderer,
        views,
        best.pose,
        &first_frame,
        cancel,
        &mut |_| {},
    )?;
    if reg.cancelled || cancelled() {
        return Ok(None);
    }
    // Its cost is at its own polish level (full resolution), the candidates' at the study's:
    // both poses are scored at the study's polish level on one region of interest, and the
    // new pose is taken only when it is no worse there, its cost moved by the difference (so
    // that the candidates' costs and the margin stay comparable).
    let costs = costs_on_first_roi(
        model,
        renderer,
        views,
        &[best.pose, reg.pose],
        settings.polish_level(),
        settings.similarity,
        settings.roi_margin_px,
    )?;
    let (before, after) = (costs[0], costs[1]);
    if constraint.holds(&reg.pose, c) && after <= before {
        best.pose = reg.pose;
        best.cost += after - before;
    }
    best.seconds += t0.elapsed().as_secs_f64();
    let margin = (candidates.len() > 1).then(|| candidates[1].cost - candidates[0].cost);
    progress("done", 1.0);
    Ok(Some(Found {
        margin,
        candidates,
        seconds: started.elapsed().as_secs_f64(),
        stage_seconds: [stage1, stage2],
        poses_scored: rotations.len() * grid.points.len(),
        stages,
    }))
}

/// Where the clicks put the bone: the centre and radius of its centroid's ball, and its long
/// axis when two points along it were clicked.
struct Constraint {
    centre: DVec3,
    radius_mm: f64,
    axis: Option<DVec3>,
    /// Whether the ball comes from clicks (refined poses must stay in it).
    clicked: bool,
}

/// How far (mm) beyond the clicks' ball a refined centroid may end: further, it is not the
/// clicked bone.
pub const CLICK_SLACK_MM: f64 = 5.0;

impl Constraint {
    /// Whether `pose` puts the centroid `c` (CT) where the clicks allow (always, without
    /// clicks).
    fn holds(&self, pose: &Pose, c: DVec3) -> bool {
        !self.clicked || (pose.apply(c) - self.centre).length() <= self.radius_mm + CLICK_SLACK_MM
    }

    /// The constraint of `clicks` in the first two views `seen`; without clicks, the ball the
    /// views share around their isocentre.
    fn from_clicks(
        seen: &[SeenBy<'_>],
        clicks: &Clicks,
        options: &InitOptions,
    ) -> Result<Self, TrackError> {
        if clicks.is_empty() {
            let centre = isocentre(seen).ok_or_else(|| {
                TrackError::Setup("the first two views' central rays are parallel".into())
            })?;
            return Ok(Self {
                centre,
                radius_mm: shared_radius_mm(seen, centre),
                axis: None,
                clicked: false,
            });
        }
        let counts: Vec<usize> = clicks.per_view.iter().map(Vec::len).collect();
        let (a, b) = match (clicks.per_view.first(), clicks.per_view.get(1)) {
            (Some(a), Some(b)) if a.len() == b.len() && (1..=2).contains(&a.len()) => (a, b),
            _ => {
                return Err(TrackError::Setup(format!(
                    "clicks per view {counts:?}: give one click (the bone's centre) or two \
                     (along its long axis, in the same order) in each of the first two views"
                )));
            }
        };
        if counts.iter().skip(2).any(|&n| n > 0) {
            return Err(TrackError::Setup(
                "clicks are read in the first two views only".into(),
            ));
        }
        let cams = [seen[0].camera, seen[1].camera];
        let point = |i: usize| {
            let (x, gap) = triangulate(cams, a[i], b[i]).ok_or_else(|| {
                TrackError::Setup(format!(
                    "click {} of the two views do not meet in front of both sources",
                    i + 1
                ))
            })?;
            if gap > options.click_radius_mm {
                return Err(TrackError::Setup(format!(
                    "the rays of click {} pass {gap:.0} mm apart in the two views: they are not \
                     the same point of the bone",
                    i + 1
                )));
            }
            Ok(x)
        };
        let p = point(0)?;
        if a.len() == 1 {
            return Ok(Self {
                centre: p,
                radius_mm: options.click_radius_mm,
                axis: None,
                clicked: true,
            });
        }
        let q = point(1)?;
        let axis = q - p;
        if axis.length() < 1.0 {
            return Err(TrackError::Setup(
                "the two axis clicks triangulate to one point: click two ends of the bone".into(),
            ));
        }
        Ok(Self {
            centre: (p + q) / 2.0,
            radius_mm: axis.length() / 2.0 + options.click_radius_mm,
            axis: Some(axis.normalize()),
            clicked: true,
        })
    }
}

/// Stage 1: for each rotation of `rotations`, the best centroid position of `grid` and its
/// score (the gradient correlation of the view where it is lowest), as `(score, pose)`. `None` when
/// cancelled.
#[allow(clippy::too_many_arguments)]
fn exhaustive(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    level: u32,
    grid: &Lattice,
    rotations: &[glam::DMat3],
    cancel: Option<&AtomicBool>,
    progress: &mut dyn FnMut(&str, f32),
) -> Result<Option<Vec<(f64, Pose)>>, TrackError> {
    let factor = f64::from(1u32 << level);
    let to_level = |x: f64| (x + 0.5) / factor - 0.5;
    let mut images = Vec::with_capacity(views.len());
    for v in views {
        let l = v.image.levels.get(level as usize).ok_or_else(|| {
            TrackError::Setup(format!(
                "the frame has {} pyramid levels, the search needs level {level}",
                v.image.levels.len()
            ))
        })?;
        images.push(SearchImage::new(&l.values, &l.mask, l.width, l.height));
    }
    let c = model.centroid_ct();
    let centre = grid.centre;
    // Each lattice point's projection relative to the centre's, rounded to search pixels.
    let offsets: Vec<Vec<(i64, i64)>> = views
        .iter()
        .zip(&grid.projections)
        .map(|(v, uvs)| {
            let q0 = v.camera.project(centre).unwrap_or_default();
            uvs.iter()
                .map(|uv| {
                    (
                        (to_level(uv.x) - to_level(q0.x)).round() as i64,
                        (to_level(uv.y) - to_level(q0.y)).round() as i64,
                    )
                })
                .collect()
        })
        .collect();
    let pose_at = |r: &glam::DMat3, p: DVec3| Pose {
        rotation: *r,
        translation: p - *r * c,
    };
    let margin_px = 2.0 * factor;
    let mut out = Vec::with_capacity(rotations.len());
    let mut batches = vec![DrrBatch::default(); views.len()];
    for (ci, chunk) in rotations.chunks(64).enumerate() {
        if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Ok(None);
        }
        progress("searching", 0.3 * (ci * 64) as f32 / rotations.len() as f32);
        // Rotations whose bone box projects into every view at the centre.
        let mut kept = Vec::new();
        let mut requests: Vec<Vec<DrrRequest>> = vec![Vec::new(); views.len()];
        for r in chunk {
            let pose = pose_at(r, centre);
            let rois: Option<Vec<_>> = views
                .iter()
                .map(|v| default_roi(model, &pose, v.camera, level, margin_px))
                .collect();
            let Some(rois) = rois else { continue };
            for ((list, v), roi) in requests.iter_mut().zip(views).zip(rois) {
                list.push(DrrRequest {
                    pose,
                    camera: *v.camera,
                    roi,
                    level,
                });
            }
            kept.push(*r);
        }
        for (list, batch) in requests.iter().zip(&mut batches) {
            renderer.render_into(model, list, batch)?;
        }
        let best: Vec<Option<(f64, usize)>> = (0..kept.len())
            .into_par_iter()
            .map(|i| {
                let maps: Option<Vec<_>> = images
                    .iter()
                    .zip(&batches)
                    .map(|(img, batch)| {
                        let roi = batch.rois[i];
                        img.correlate(batch.image(i), roi.width as usize, roi.height as usize)
                            .map(|m| (m, roi))
                    })
                    .collect();
                let maps = maps?;
                let mut best: Option<(f64, usize)> = None;
                for p in 0..grid.points.len() {
                    // The worst view's score: a true pose matches in every view, clutter (a
                    // skin edge, another bone) mostly in one.
                    let mut score = f64::INFINITY;
                    for ((map, roi), off) in maps.iter().zip(&offsets) {
                        let (dx, dy) = off[p];
                        match map.at(i64::from(roi.x0) + dx, i64::from(roi.y0) + dy) {
                            Some(s) => score = score.min(f64::from(s)),
                            None => {
                                score = f64::NEG_INFINITY;
                                break;
                            }
                        }
                    }
                    if best.is_none_or(|(b, _)| score > b) {
                        best = Some((score, p));
                    }
                }
                best.filter(|(s, _)| s.is_finite())
            })
            .collect();
        for (r, b) in kept.iter().zip(best) {
            if let Some((score, p)) = b {
                out.push((score, pose_at(r, grid.points[p])));
            }
        }
    }
    Ok(Some(out))
}

/// The settings of a stage-2 round at `level`: a short CMA-ES, a wide step the first round
/// (the lattice's orientations are up to ~20 degrees off), a narrower one the next; no polish,
/// settle or uncertainty.
fn short_search(
    settings: &RegistrationSettings,
    level: u32,
    seed: u64,
    first: bool,
) -> RegistrationSettings {
    RegistrationSettings {
        levels: vec![level],
        sigma: if first { 6.0 } else { 3.0 },
        bound: 30.0,
        population: Some(12),
        max_generations: if first { 25 } else { 30 },
        tol_x: 0.2,
        tol_fun: 1e-4,
        roi_margin_px: settings.roi_margin_px.max(4.0 * f64::from(1u32 << level)),
        restarts: 0,
        seed,
        axis_polish_deg: 0.0,
        settle_generations: 0,
        uncertainty: false,
        ..settings.clone()
    }
}

/// The best `n` of `scored` (`(score, pose)`, higher better) that are pairwise more than
/// `deg` or `mm` (at the centroid `c`) apart.
fn distinct(
    mut scored: Vec<(f64, Pose)>,
    n: usize,
    deg: f64,
    mm: f64,
    c: DVec3,
) -> Vec<(f64, Pose)> {
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut kept: Vec<(f64, Pose)> = Vec::new();
    for s in scored {
        if kept.len() >= n {
            break;
        }
        if kept.iter().all(|k| apart(&k.1, &s.1, c, deg, mm)) {
            kept.push(s);
        }
    }
    kept
}

/// Whether `a` and `b` are more than `deg` apart in rotation or `mm` at the centroid `c`.
fn apart(a: &Pose, b: &Pose, c: DVec3, deg: f64, mm: f64) -> bool {
    a.rotation_angle_to_deg(b) > deg || (a.apply(c) - b.apply(c)).length() > mm
}

#[cfg(test)]
mod tests;
