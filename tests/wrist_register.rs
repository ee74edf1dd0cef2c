//! 2D-3D registration of the radius and the ulna on the real Autoscoper wrist trial (issue 5
//! real-data goal, issue 8 comparison with RSA). The radius's start pose is
//! `assets/wrist/radius_start.csv` (how it was found, and the ulna's: `assets/wrist/README.md`;
//! `wrist_radius_start_search` reproduces the search). Ignored (slow, minutes each; `cargo test
//! --release --test wrist_register -- --ignored --nocapture NAME`; `WRIST_BONE` picks the bone
//! where a test says so): `wrist_radius_ten_starts_table` (ten starts 3 deg / 3 mm away, the
//! overlays `screenshots/wrist-{radius,ulna}-cam0{1,2}.png`), `wrist_radius_motion_against_rsa`
//! (frame 0099 and the motion against the beads), `wrist_radius_roll_scan` and
//! `wrist_radius_bead_shift` (tests of the start pose against the radius beads),
//! `wrist_voxel_scale_test` (registrations with the voxel size rescaled) and
//! `wrist_beads_against_edges` (the beads against the bones' edges in the radiographs). Skips
//! without the shared data.

mod common;
// Shared with `rsa_wrist.rs`, which reads the bead fields this test does not.
#[allow(dead_code)]
mod wrist_rsa;

use std::path::{Path, PathBuf};

use biplane::drr::{BoneModel, BoneModelOptions, CpuRenderer, DrrRenderer, Roi, default_roi};
use biplane::io::open::open_study;
use biplane::io::pose_csv::read_pose_csv;
use biplane::model::{BoneData, Pose, Study, Volume};
use biplane::track::context::load_frame;
use biplane::track::drr_export::overlay_rgb;
use biplane::track::preprocess::PreprocessOptions;
use biplane::track::run::{Init, RegisterReport, perturb, run_register};
use biplane::track::{
    RegistrationSettings, TrackContext, bone_models, register, simultaneous_views,
};
use glam::{DMat4, DVec3};
use wrist_rsa::{
    BeadSet, RADIUS, WristBeads, bone_depth_mm, bone_surface, bone_volume, radius_start,
    wrist_beads,
};

/// The ulna model's name in `wrist.cfg`.
const ULNA: &str = "uln_dcm_cropped";

fn trial() -> Option<PathBuf> {
    Some(common::shared_data()?.join("autoscoper-wrist/wrist.cfg"))
}

/// Writes the DRR edges of `model` at `pose` over view `view` of frame `frame` as a PNG, cropped
/// to the bone's projected box grown by `margin_px` (full-resolution px); the grey window and
/// the edge threshold are those of the crop, so the bone's contrast is not lost to the air.
fn save_overlay(
    study: &Study,
    model: &BoneModel,
    pose: &Pose,
    view: usize,
    frame: usize,
    margin_px: f64,
    path: &Path,
) {
    let v = &study.views[view];
    let xray = v.images.frame(frame).expect("the frame loads");
    let full = Roi::full(&v.camera, 0);
    let drr = CpuRenderer::new()
        .render_one(model, pose, &v.camera, Some(full))
        .expect("the DRR renders");
    let roi = default_roi(model, pose, &v.camera, 0, margin_px).unwrap_or(full);
    let width = v.camera.width as usize;
    let crop = |img: &[f32]| -> Vec<f32> {
        (roi.y0..roi.y0 + roi.height)
            .flat_map(|y| {
                let row = y as usize * width;
                img[row + roi.x0 as usize..row + (roi.x0 + roi.width) as usize].to_vec()
            })
            .collect()
    };
    let rgb = overlay_rgb(&crop(&xray.data), &crop(&drr.values), roi.width, roi.height);
    image::RgbImage::from_raw(roi.width, roi.height, rgb)
        .expect("the buffer fits")
        .save(path)
        .expect("the PNG is written");
    println!("wrote {} (crop {roi:?})", path.display());
}

/// The start pose of the radius in `frame` from `assets/wrist/radius_start.csv`.
fn start_csv() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/wrist/radius_start.csv"
    ))
}

/// `biplane register` from `perturb:3,3@radius_start.csv` with `seed`.
fn register_seed(
    cfg: &Path,
    frame: usize,
    seed: u64,
    settings: &RegistrationSettings,
) -> RegisterReport {
    let init = Init::Perturb {
        deg: 3.0,
        mm: 3.0,
        around: Some(start_csv()),
    };
    run_register(
        cfg,
        RADIUS,
        frame,
        &init,
        seed,
        settings,
        PreprocessOptions::default(),
        &CpuRenderer::new(),
    )
    .expect("wrist data")
}

/// Rotation (deg) and centroid distance (mm) between two reported poses.
fn apart(model: &BoneModel, a: &[f64; 16], b: &[f64; 16]) -> (f64, f64) {
    let (a, b) = (
        Pose::from_row_major(a).expect("wrist data"),
        Pose::from_row_major(b).expect("wrist data"),
    );
    apart_at(model.centroid_ct(), &a, &b)
}

/// The settings of the table: pyramid levels 3 and 2 (220 and 440 px of the 1760 px frames),
/// the finest pair measured to hold (ten starts agree within 0.06 deg / 0.01 mm; each run takes
/// ~1.5 min on two shared cores, so level 1 was not tabled).
fn wrist_settings() -> RegistrationSettings {
    RegistrationSettings {
        levels: vec![3, 2],
        ..RegistrationSettings::default()
    }
}

/// Pyramid level 3 only (220 px): ~10 s a run, for CI and the scans.
fn coarse_settings() -> RegistrationSettings {
    RegistrationSettings {
        levels: vec![3],
        ..RegistrationSettings::default()
    }
}

/// The real path at one coarse level (220 px), fast enough for CI: two starts 3 deg / 3 mm from
/// the stored start pose end within 0.5 deg / 0.5 mm of each other.
#[test]
fn wrist_radius_two_coarse_starts_agree() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let models = bone_models(&study, &[RADIUS.into()], &BoneModelOptions::default()).unwrap();
    let settings = coarse_settings();
    let a = register_seed(&cfg, 0, 1, &settings);
    let b = register_seed(&cfg, 0, 2, &settings);
    let (deg, mm) = apart(&models[RADIUS], &a.pose, &b.pose);
    println!(
        "costs {:.4} / {:.4}, {:.1} / {:.1} s, apart {deg:.3} deg {mm:.3} mm",
        a.cost, b.cost, a.seconds, b.seconds
    );
    assert!(deg < 0.5 && mm < 0.5, "{deg} deg, {mm} mm apart");
}

/// A JSON file named by the environment variable `var` (fields left out keep their
/// defaults), else the defaults.
fn json_env<T: serde::de::DeserializeOwned + Default>(var: &str) -> T {
    std::env::var_os(var).map_or_else(T::default, |p| {
        serde_json::from_slice(&std::fs::read(&p).expect("the JSON file reads"))
            .expect("the JSON parses")
    })
}

/// One `biplane register`-style run: its pose, cost, evaluations and wall time (s).
struct Run {
    pose: Pose,
    cost: f64,
    evaluations: usize,
    seconds: f64,
}

/// Registers `bone` (its model `model`) in `frame` from `seeds` starts 3 deg / 3 mm from
/// `start`, as `biplane register --init perturb:3,3@...` does (the widened settings, unless
/// `WRIST_NARROW` is set), but with the pre-processing `pre`; the frame is loaded once.
#[allow(clippy::too_many_arguments)]
fn runs_from(
    study: &Study,
    bone: &str,
    model: &BoneModel,
    frame: usize,
    start: &Pose,
    seeds: std::ops::RangeInclusive<u64>,
    settings: &RegistrationSettings,
    pre: PreprocessOptions,
) -> Vec<Run> {
    let renderer = CpuRenderer::new();
    let models = std::collections::BTreeMap::from([(bone.to_string(), model.clone())]);
    let images = frame_images(study, &models, settings, frame, pre);
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    seeds
        .map(|seed| {
            let from = perturb(start, model.centroid_ct(), 3.0, 3.0, seed);
            // Widened as `biplane register` does, unless `WRIST_NARROW` is set: a wide search
            // lets a thin bone's model (the ulna) jump onto its neighbour.
            let search = if std::env::var_os("WRIST_NARROW").is_some() {
                settings.clone()
            } else {
                settings.wide()
            };
            let wide = RegistrationSettings { seed, ..search };
            let t0 = std::time::Instant::now();
            let reg = register(model, &renderer, &views, from, &wide, None, &mut |_| {})
                .expect("the registration runs");
            let run = Run {
                pose: reg.pose,
                cost: reg.cost,
                evaluations: reg.evaluations,
                seconds: t0.elapsed().as_secs_f64(),
            };
            println!("seed {seed}: cost {:.4}, {:.1} s", run.cost, run.seconds);
            run
        })
        .collect()
}

/// The run of lowest cost.
fn lowest_cost(runs: &[Run]) -> &Run {
    runs.iter()
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .expect("at least one run")
}

/// Rotation (deg) between `a` and `b` and the distance (mm) between where they put `c` (CT).
fn apart_at(c: DVec3, a: &Pose, b: &Pose) -> (f64, f64) {
    (
        a.rotation_angle_to_deg(b),
        (a.apply(c) - b.apply(c)).length(),
    )
}

/// The model of `bone` in `study` (default options), keyed by its name.
fn models_of(study: &Study, bone: &str) -> std::collections::BTreeMap<String, BoneModel> {
    bone_models(study, &[bone.to_string()], &BoneModelOptions::default())
        .expect("the bone model builds")
}

/// The bone that `WRIST_BONE` names (default the radius).
fn bone_env() -> String {
    std::env::var("WRIST_BONE").unwrap_or(RADIUS.into())
}

/// `bone`'s short name for file names (`radius`, `ulna`).
fn short_name(bone: &str) -> &'static str {
    match bone {
        RADIUS => "radius",
        ULNA => "ulna",
        _ => panic!("no beads are known for {bone}"),
    }
}

/// The bead cluster of `bone` (the radius's or the ulna's).
fn bead_set<'a>(beads: &'a WristBeads, bone: &str) -> &'a BeadSet {
    if short_name(bone) == "radius" {
        &beads.radius
    } else {
        &beads.ulna
    }
}

/// Signed depths (mm; negative inside) of the lab points `points` in the voxels of `bone` of
/// `study` at `pose`.
fn bead_depths(study: &Study, bone: &str, points: &[DVec3], pose: &Pose) -> Vec<f64> {
    let volume = bone_volume(study, bone);
    let to_ct = pose.inverse();
    points
        .iter()
        .map(|x| bone_depth_mm(volume, to_ct.apply(*x)))
        .collect()
}

/// The largest signed depth (mm) of `bone`'s beads of `frame` in its model at `pose`
/// (negative: all inside the bone).
fn worst_bead_depth(
    study: &Study,
    bone: &str,
    beads: &WristBeads,
    frame: usize,
    pose: &Pose,
) -> f64 {
    bead_depths(study, bone, &bead_set(beads, bone).lab[frame], pose)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Replaces the voxels of `bone` in `study` by `volume` (a test of the volume's conventions:
/// mirrored, rescaled); the models and bead depths made from `study` afterwards use it.
fn set_volume(study: &mut Study, bone: &str, volume: Volume) {
    let b = study
        .bones
        .iter_mut()
        .find(|b| b.name == bone)
        .expect("the trial has the bone");
    b.data = BoneData::Volume(volume);
}

/// `v` with its voxel size multiplied by `k` per CT axis about its box centre, so that a pose
/// of `v` still puts the rescaled bone where it was: what a wrong `VoxelSize` in `wrist.cfg`
/// would do, or (for equal `k`) a common scale error of `1 / k` in the camera calibrations.
fn rescaled(v: &Volume, k: DVec3) -> Volume {
    let [lo, hi] = v.bbox_ct();
    let c = (lo + hi) / 2.0;
    let about = DMat4::from_translation(c) * DMat4::from_scale(k) * DMat4::from_translation(-c);
    Volume::from_affine(v.dims, about * v.index_to_ct, v.data.clone()).expect("same voxels")
}

/// The settings that `WRIST_SETTINGS` names (a JSON file), else [`wrist_settings`].
fn settings_env() -> RegistrationSettings {
    std::env::var_os("WRIST_SETTINGS").map_or_else(wrist_settings, |_| json_env("WRIST_SETTINGS"))
}

/// `bone`'s pose in `frame` from the pose CSV `WRIST_START`, else (the radius only) the start
/// pose `assets/wrist/radius_start.csv`.
fn start_env(bone: &str, frame: usize) -> Pose {
    match std::env::var_os("WRIST_START") {
        Some(p) => {
            let table = read_pose_csv(Path::new(&p)).expect("the start CSV reads");
            let row = table.pose(bone, frame);
            row.or_else(|| table.rows.iter().find(|r| r.bone == bone))
                .expect("the start CSV has the bone")
                .pose
        }
        None if bone == RADIUS => radius_start(),
        None => panic!("WRIST_START must name a start pose CSV for {bone}"),
    }
}

/// The pre-processed views of `frame` (default pre-processing unless `pre`).
fn frame_images(
    study: &Study,
    models: &std::collections::BTreeMap<String, BoneModel>,
    settings: &RegistrationSettings,
    frame: usize,
    pre: PreprocessOptions,
) -> Vec<biplane::track::preprocess::Preprocessed> {
    let renderer = CpuRenderer::new();
    let ctx = TrackContext::new(study, models, &renderer, settings, pre);
    load_frame(&ctx, frame).expect("the frame loads")
}

/// Ten starts 3 deg / 3 mm from the start pose of bone `WRIST_BONE` (default the radius; the
/// pose is the one in `WRIST_START`, default `assets/wrist/radius_start.csv`) in frame
/// `WRIST_FRAME` (default 0), with the settings `WRIST_SETTINGS` (default [`wrist_settings`])
/// and pre-processing `WRIST_PRE` (JSON files): the table of costs and distances from the
/// best-cost pose, the bone's beads' depth in the model at that pose, and the overlays at it.
#[test]
#[ignore]
fn wrist_radius_ten_starts_table() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let bone = bone_env();
    let models = models_of(&study, &bone);
    let model = &models[&bone];
    let settings = settings_env();
    let pre: PreprocessOptions = json_env("WRIST_PRE");
    let frame: usize = std::env::var("WRIST_FRAME").map_or(0, |f| f.parse().unwrap());
    let seeds: u64 = std::env::var("WRIST_SEEDS").map_or(10, |f| f.parse().unwrap());
    let start = start_env(&bone, frame);
    println!(
        "{bone}: levels {:?}, {:?}, {pre:?}",
        settings.levels, settings.similarity
    );
    let beads = wrist_beads(&study);
    let runs = runs_from(
        &study,
        &bone,
        model,
        frame,
        &start,
        1..=seeds,
        &settings,
        pre,
    );
    let best = lowest_cost(&runs);
    let apart = |a: &Pose, b: &Pose| apart_at(model.centroid_ct(), a, b);
    println!(
        "| seed | cost | evaluations | s | deg from best | mm from best | deg / mm from start | worst bead depth mm | converged |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut converged = 0;
    for (i, r) in runs.iter().enumerate() {
        let (deg, mm) = apart(&r.pose, &best.pose);
        let (sd, sm) = apart(&r.pose, &start);
        let depth = worst_bead_depth(&study, &bone, &beads, frame, &r.pose);
        let ok = deg < 0.5 && mm < 0.5;
        converged += usize::from(ok);
        println!(
            "| {} | {:.4} | {} | {:.1} | {deg:.2} | {mm:.2} | {sd:.1} / {sm:.1} | {depth:.1} | {ok} |",
            i + 1,
            r.cost,
            r.evaluations,
            r.seconds
        );
    }
    println!("converged to the best-cost pose within 0.5 deg / 0.5 mm: {converged} of {seeds}");
    // Where the best pose is wanted as a new start (how radius_start.csv was locked in).
    if let Some(out) = std::env::var_os("WRIST_BEST") {
        use biplane::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
        let record = PoseRecord {
            frame,
            time_s: 0.0,
            bone: bone.clone(),
            pose: best.pose,
            extra: vec![],
        };
        let table = PoseTable {
            extra_columns: vec![],
            rows: vec![record],
        };
        write_pose_csv(Path::new(&out), &table).unwrap();
    }
    let dir = std::env::var_os("WRIST_OUT").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/screenshots")),
        PathBuf::from,
    );
    for view in 0..2 {
        let short = short_name(&bone);
        let name = if frame == 0 {
            format!("wrist-{short}-cam0{}.png", view + 1)
        } else {
            format!("wrist-{short}-f{frame}-cam0{}.png", view + 1)
        };
        save_overlay(
            &study,
            model,
            &best.pose,
            view,
            frame,
            120.0,
            &dir.join(name),
        );
    }
    // Last, so that the best pose and its overlays are written even where the starts disagree.
    assert_eq!(converged as u64, seeds, "not every start converged");
}

/// The coarse search behind `assets/wrist/radius_start.csv`, for bone `WRIST_BONE` (default the
/// radius): the shaft axis triangulated from hand-picked pixels (`WRIST_AT`), twelve rolls
/// about it, each registered with a wide ROI, the best refined at level 3; the bone's beads'
/// depth at each.
#[test]
#[ignore]
fn wrist_radius_start_search() {
    use biplane::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
    use biplane::io::tiff_stack::load_tiff_stack;
    use biplane::rsa::study::study_cameras;
    use biplane::rsa::triangulate;
    use glam::{DMat3, DVec2};
    let Some(cfg) = trial() else { return };
    let mut study = open_study(&cfg).unwrap();
    // Before any change to the voxels: the clusters are told apart by the radius model.
    let beads = wrist_beads(&study);
    let bone = bone_env();
    // The bone's voxels mirrored along the axes named in `WRIST_FLIP` (e.g. "1" for y), to
    // test the volume's handedness.
    let flip = std::env::var("WRIST_FLIP").unwrap_or_default();
    let flip = [0, 1, 2].map(|a| flip.contains(&a.to_string()));
    if flip.iter().any(|&f| f) {
        let file = cfg.with_file_name(format!("Models/{bone}.tif"));
        let spacing = bone_volume(&study, &bone).spacing;
        set_volume(
            &mut study,
            &bone,
            load_tiff_stack(&file, spacing, flip).unwrap(),
        );
    }
    let models = models_of(&study, &bone);
    let model = &models[&bone];
    let c = model.centroid_ct();
    // Pixels (cam01 u, v, cam02 u, v) on the shaft axis: distal then proximal; CT z of the first.
    let f: Vec<f64> = std::env::var("WRIST_AT")
        .unwrap()
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let frame = f[9] as usize;
    let worst_depth = |p: &Pose| worst_bead_depth(&study, &bone, &beads, frame, p);
    let cams = study_cameras(&study).unwrap();
    let (p1, d1) = triangulate(cams, DVec2::new(f[0], f[1]), DVec2::new(f[2], f[3])).unwrap();
    let (p2, d2) = triangulate(cams, DVec2::new(f[4], f[5]), DVec2::new(f[6], f[7])).unwrap();
    println!("axis points {p1:?} ({d1:.2} mm) {p2:?} ({d2:.2} mm)");
    let axis = (p2 - p1).normalize();
    let renderer = CpuRenderer::new();
    let search = RegistrationSettings {
        levels: vec![3, 2],
        sigma: 6.0,
        bound: 25.0,
        population: Some(16),
        roi_margin_px: 150.0,
        ..RegistrationSettings::default()
    };
    let settings = std::env::var_os("WRIST_SETTINGS").map_or(search, |_| settings_env());
    let images = frame_images(
        &study,
        &models,
        &settings,
        frame,
        PreprocessOptions::default(),
    );
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    // CT +z onto the axis.
    let align = glam::DQuat::from_rotation_arc(DVec3::Z, axis);
    let mut best: Option<(f64, Pose)> = None;
    for k in 0..12 {
        let rotation =
            DMat3::from_quat(align) * DMat3::from_rotation_z(f64::from(k) * 30f64.to_radians());
        let on_axis = DVec3::new(c.x, c.y, f[8]);
        let pose = Pose {
            rotation,
            translation: p1 - rotation * on_axis,
        };
        let t0 = std::time::Instant::now();
        let reg = register(model, &renderer, &views, pose, &settings, None, &mut |_| {}).unwrap();
        println!(
            "roll {:>3}: cost {:.4} ({} evals, {:.1} s) moved {:.1} deg {:.1} mm, worst bead depth {:.1} mm",
            k * 30,
            reg.cost,
            reg.evaluations,
            t0.elapsed().as_secs_f64(),
            pose.rotation_angle_to_deg(&reg.pose),
            (pose.apply(c) - reg.pose.apply(c)).length(),
            worst_depth(&reg.pose)
        );
        if best.as_ref().is_none_or(|(b, _)| reg.cost < *b) {
            best = Some((reg.cost, reg.pose));
        }
    }
    let (cost, pose) = best.unwrap();
    // The best refined as `biplane register` would, so that its cost compares with the table's.
    let plain = coarse_settings().wide();
    let pose = register(model, &renderer, &views, pose, &plain, None, &mut |_| {})
        .map(|r| {
            println!(
                "best cost {cost:.4}; refined at level 3: cost {:.4}",
                r.cost
            );
            r.pose
        })
        .unwrap();
    println!("worst bead depth {:.1} mm", worst_depth(&pose));
    let out = PathBuf::from(std::env::var("WRIST_OUT").unwrap());
    let table = PoseTable {
        extra_columns: vec![],
        rows: vec![PoseRecord {
            frame,
            time_s: 0.0,
            bone: bone.clone(),
            pose,
            extra: vec![],
        }],
    };
    write_pose_csv(&out.join(format!("{bone}-search-f{frame}.csv")), &table).unwrap();
    for view in 0..2 {
        let path = out.join(format!("{bone}-search-f{frame}-v{}.png", view + 1));
        save_overlay(&study, model, &pose, view, frame, 120.0, &path);
    }
}

/// The long-axis roll suspected in the start pose: rolls about the radius model's own z axis
/// (through its centroid) of `WRIST_ROLLS` degrees (comma separated), each registered from
/// that roll at pyramid level 3 (widened settings, seed 1), with the radius beads' depth in the
/// model before and after (the beads are implanted: at the true pose they lie inside).
#[test]
#[ignore]
fn wrist_radius_roll_scan() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let models = bone_models(&study, &[RADIUS.into()], &BoneModelOptions::default()).unwrap();
    let model = &models[RADIUS];
    let beads = wrist_beads(&study);
    let start = radius_start();
    let c = model.centroid_ct();
    let rolls: Vec<f64> = std::env::var("WRIST_ROLLS")
        .unwrap_or("-30,-20,-10,0,10,20,30".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let renderer = CpuRenderer::new();
    let settings = coarse_settings();
    let images = frame_images(&study, &models, &settings, 0, PreprocessOptions::default());
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    let worst = |p: &Pose| worst_bead_depth(&study, RADIUS, &beads, 0, p);
    println!(
        "| roll deg | worst bead depth before mm | cost | worst bead depth after mm | deg / mm from start |"
    );
    println!("| --- | --- | --- | --- | --- |");
    for roll in rolls {
        let spin = Pose::rotation_about(DVec3::Z, roll.to_radians(), c);
        // First the roll in the CT frame, then the start pose.
        let from = start.then_after(&spin);
        let reg = register(
            model,
            &renderer,
            &views,
            from,
            &settings.wide(),
            None,
            &mut |_| {},
        )
        .unwrap();
        println!(
            "| {roll} | {:.1} | {:.4} | {:.1} | {:.1} / {:.1} |",
            worst(&from),
            reg.cost,
            worst(&reg.pose),
            start.rotation_angle_to_deg(&reg.pose),
            (start.apply(c) - reg.pose.apply(c)).length()
        );
    }
}

/// A bone's motion 0002 -> 0099 by 2D-3D registration against RSA (issue 8), for bone
/// `WRIST_BONE` (default the radius). Frame 0002's pose is the best of the ten-start table
/// (`WRIST_POSE0`, default the frame-0 row of `assets/wrist/{radius,ulna}_poses.csv`); frame
/// 0099 is registered from `WRIST_SEEDS` (default 5) starts 3 deg / 3 mm from that pose carried
/// by the RSA motion (no pose was published for 0099; how far the result moves from it, and
/// whether the starts agree, is printed), with the settings `WRIST_SETTINGS` (default levels 3
/// and 2). Prints the difference of the motions (rotation angle deg, translation mm at the
/// bone's beads' centroid and the bone centroid), writes both frames' poses to `WRIST_POSES`
/// when set and the 0099 overlays to `WRIST_OUT` (default `screenshots/`).
#[test]
#[ignore]
fn wrist_radius_motion_against_rsa() {
    use biplane::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let bone = bone_env();
    let short = short_name(&bone);
    let models = models_of(&study, &bone);
    let model = &models[&bone];
    let settings = settings_env();
    let seeds: u64 = std::env::var("WRIST_SEEDS").map_or(5, |f| f.parse().unwrap());
    let poses_csv = std::env::var_os("WRIST_POSE0").map_or_else(
        || {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/wrist"))
                .join(format!("{short}_poses.csv"))
        },
        PathBuf::from,
    );
    let p02 = read_pose_csv(&poses_csv)
        .unwrap()
        .pose(&bone, 0)
        .expect("a frame-0 pose of the bone")
        .pose;
    let beads = wrist_beads(&study);
    let set = bead_set(&beads, &bone);
    let rsa = set.motion.pose;
    let start = rsa.then_after(&p02);
    let runs = runs_from(
        &study,
        &bone,
        model,
        1,
        &start,
        1..=seeds,
        &settings,
        PreprocessOptions::default(),
    );
    let best = lowest_cost(&runs);
    let apart = |a: &Pose, b: &Pose| apart_at(model.centroid_ct(), a, b);
    let mut agree = 0;
    for r in &runs {
        let (deg, mm) = apart(&r.pose, &best.pose);
        agree += usize::from(deg < 0.5 && mm < 0.5);
        println!(
            "cost {:.4}, {} evals, {deg:.2} deg / {mm:.2} mm from best",
            r.cost, r.evaluations
        );
    }
    let p99 = best.pose;
    let (sd, sm) = apart(&p99, &start);
    println!(
        "0099: {agree} of {seeds} starts within 0.5 deg / 0.5 mm of the best (cost {:.4}); it lies {sd:.2} deg / {sm:.2} mm from the RSA-carried start",
        best.cost
    );
    let depth = |f: usize, p: &Pose| worst_bead_depth(&study, &bone, &beads, f, p);
    println!(
        "worst bead depth in the model: {:.1} mm (0002), {:.1} mm (0099)",
        depth(0, &p02),
        depth(1, &p99)
    );
    let motion = p99.then_after(&p02.inverse());
    let beads0 = set.lab[0].iter().sum::<DVec3>() / set.lab[0].len() as f64;
    let bone0 = p02.apply(model.centroid_ct());
    let describe = |m: &Pose| {
        let (_, angle) = glam::DQuat::from_mat3(&m.rotation).to_axis_angle();
        (angle.to_degrees(), (m.apply(beads0) - beads0).length())
    };
    let (a2, t2) = describe(&motion);
    let (ar, tr) = describe(&rsa);
    println!("| motion 0002 -> 0099 | rotation deg | bead-centroid translation mm |");
    println!("| --- | --- | --- |");
    println!(
        "| RSA ({} {short} beads, FRE {:.3} mm) | {ar:.2} | {tr:.2} |",
        set.lab[0].len(),
        set.motion.fre_mm
    );
    println!(
        "| 2D-3D (levels {:?}) | {a2:.2} | {t2:.2} |",
        settings.levels
    );
    println!(
        "difference: rotation {:.2} deg; translation {:.2} mm at the bead centroid, {:.2} mm at the bone centroid",
        motion.rotation_angle_to_deg(&rsa),
        (motion.apply(beads0) - rsa.apply(beads0)).length(),
        (motion.apply(bone0) - rsa.apply(bone0)).length()
    );
    if let Some(out) = std::env::var_os("WRIST_POSES") {
        let rows = [(0, p02), (1, p99)]
            .into_iter()
            .map(|(frame, pose)| PoseRecord {
                frame,
                time_s: study.frame_time_s(0, frame),
                bone: bone.clone(),
                pose,
                extra: vec![],
            })
            .collect();
        let table = PoseTable {
            extra_columns: vec![],
            rows,
        };
        write_pose_csv(Path::new(&out), &table).unwrap();
    }
    let dir = std::env::var_os("WRIST_OUT").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/screenshots")),
        PathBuf::from,
    );
    for view in 0..2 {
        let name = format!("wrist-{short}-f1-cam0{}.png", view + 1);
        save_overlay(&study, model, &p99, view, 1, 120.0, &dir.join(name));
    }
}

/// Whether a pose that puts the radius beads inside the bone is a better fit: the frame-0002
/// pose (`WRIST_POSE0`, default the start pose) moved in the lab by the beads' mean offset
/// from the bone's surface plus `WRIST_INSET` mm (default 2) along it, then registered at
/// levels 3 and 2 (seed 1, widened): costs and bead depths before and after, and the overlays
/// to `WRIST_OUT` when set.
#[test]
#[ignore]
fn wrist_radius_bead_shift() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let models = bone_models(&study, &[RADIUS.into()], &BoneModelOptions::default()).unwrap();
    let model = &models[RADIUS];
    let beads = wrist_beads(&study);
    let start = std::env::var_os("WRIST_POSE0").map_or_else(radius_start, |p| {
        read_pose_csv(Path::new(&p))
            .unwrap()
            .pose(RADIUS, 0)
            .unwrap()
            .pose
    });
    let inset: f64 = std::env::var("WRIST_INSET").map_or(2.0, |f| f.parse().unwrap());
    let volume = bone_volume(&study, RADIUS);
    let to_ct = start.inverse();
    let offsets: Vec<DVec3> = beads.radius.lab[0]
        .iter()
        .map(|x| {
            let (_, surface) = bone_surface(volume, to_ct.apply(*x));
            *x - start.apply(surface)
        })
        .collect();
    let mean = offsets.iter().sum::<DVec3>() / offsets.len() as f64;
    let shift = mean + mean.normalize_or_zero() * inset;
    let from = Pose::from_translation(shift).then_after(&start);
    let settings = wrist_settings();
    let renderer = CpuRenderer::new();
    let images = frame_images(&study, &models, &settings, 0, PreprocessOptions::default());
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    let worst = |p: &Pose| worst_bead_depth(&study, RADIUS, &beads, 0, p);
    let wide = settings.wide();
    let at_start = register(model, &renderer, &views, start, &wide, None, &mut |_| {}).unwrap();
    let moved = register(model, &renderer, &views, from, &wide, None, &mut |_| {}).unwrap();
    let c = model.centroid_ct();
    println!("shift ({:.1}, {:.1}, {:.1}) mm", shift.x, shift.y, shift.z);
    for (name, p, r) in [("start", start, &at_start), ("shifted", from, &moved)] {
        println!(
            "{name}: worst bead depth {:.1} mm -> registered cost {:.4}, worst bead depth {:.1} mm, {:.2} deg / {:.2} mm from the start pose",
            worst(&p),
            r.cost,
            worst(&r.pose),
            start.rotation_angle_to_deg(&r.pose),
            (start.apply(c) - r.pose.apply(c)).length()
        );
    }
    if let Some(dir) = std::env::var_os("WRIST_OUT") {
        for view in 0..2 {
            let path = PathBuf::from(&dir).join(format!("shifted-cam0{}.png", view + 1));
            save_overlay(&study, model, &moved.pose, view, 0, 120.0, &path);
        }
    }
}

/// The scale test: bone `WRIST_BONE` (default the radius) in frame 0002 registered (levels 3
/// and 2 or `WRIST_SETTINGS`; `WRIST_SEEDS` starts, default 2, 3 deg / 3 mm from `WRIST_START`,
/// default the frame-0 row of `assets/wrist/radius_poses.csv`) with its voxel size multiplied
/// by each `k` of `WRIST_SCALES` along the CT axes named in `WRIST_SCALE_AXES` (default `xyz`).
/// A common scale error of the lab frame (the calibration cube) or of the voxel size moves a
/// DRR fit toward or away from both sources while the bead rays still meet: if some `k` puts
/// the beads inside the bone at an equal or lower cost, that is the offset's cause. Prints per
/// `k` the costs, the beads' worst and mean depth (mm) and how far the bone centroid moved
/// from the start pose (in all and toward each source).
#[test]
#[ignore]
fn wrist_voxel_scale_test() {
    let Some(cfg) = trial() else { return };
    let mut study = open_study(&cfg).unwrap();
    let beads = wrist_beads(&study);
    let bone = bone_env();
    let original = bone_volume(&study, &bone).clone();
    let scales: Vec<f64> = std::env::var("WRIST_SCALES")
        .unwrap_or("0.98,0.99,0.995,1,1.005,1.01,1.02".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let axes = std::env::var("WRIST_SCALE_AXES").unwrap_or("xyz".into());
    let seeds: u64 = std::env::var("WRIST_SEEDS").map_or(2, |f| f.parse().unwrap());
    let settings = settings_env();
    let start = match std::env::var_os("WRIST_START") {
        Some(_) => start_env(&bone, 0),
        None => {
            read_pose_csv(Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/assets/wrist/radius_poses.csv"
            )))
            .unwrap()
            .pose(RADIUS, 0)
            .expect("a frame-0 radius pose")
            .pose
        }
    };
    let points = &bead_set(&beads, &bone).lab[0];
    println!("{bone}, levels {:?}, axes {axes}", settings.levels);
    println!(
        "| k | costs | deg / mm between starts | worst bead depth mm | mean bead depth mm | deg / mm from start | toward cam01 / cam02 source mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for k in scales {
        let per_axis = DVec3::from_array([0, 1, 2].map(|a| {
            if axes.contains(["x", "y", "z"][a]) {
                k
            } else {
                1.0
            }
        }));
        set_volume(&mut study, &bone, rescaled(&original, per_axis));
        let models = models_of(&study, &bone);
        let model = &models[&bone];
        let pre = PreprocessOptions::default();
        let runs = runs_from(&study, &bone, model, 0, &start, 1..=seeds, &settings, pre);
        let best = lowest_cost(&runs);
        let c = model.centroid_ct();
        let (spread_deg, spread_mm) = runs
            .iter()
            .map(|r| apart_at(c, &r.pose, &best.pose))
            .fold((0.0, 0.0), |(d, m), (a, b)| {
                (f64::max(d, a), f64::max(m, b))
            });
        let depths = bead_depths(&study, &bone, points, &best.pose);
        let worst = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = depths.iter().sum::<f64>() / depths.len() as f64;
        let (deg, mm) = apart_at(c, &start, &best.pose);
        let moved = best.pose.apply(c) - start.apply(c);
        let toward: Vec<String> = study
            .views
            .iter()
            .map(|v| {
                let to_source = (v.camera.center() - start.apply(c)).normalize();
                format!("{:.2}", moved.dot(to_source))
            })
            .collect();
        let costs: Vec<String> = runs.iter().map(|r| format!("{:.4}", r.cost)).collect();
        println!(
            "| {k} | {} | {spread_deg:.2} / {spread_mm:.2} | {worst:.2} | {mean:.2} | {deg:.2} / {mm:.2} | {} |",
            costs.join(", "),
            toward.join(" / ")
        );
    }
}

/// How far (px) from column `u` along image row `v` of the image `img` (`width` columns),
/// walking in direction `dir` (+1 or -1) up to `reach` px, the strongest darkening step lies:
/// the edge of a bone's shadow in a radiograph (bone is dark). The row is the median of the 21
/// rows about `v`, so that a bead (~6 px) is not taken for an edge; the step is taken over 4 px,
/// so that a cortex's sharp edge stands out from the soft tissue's slope.
fn darkening_edge_px(img: &[f32], width: usize, u: f64, v: f64, dir: i64, reach: i64) -> i64 {
    let (u0, v0) = (u.round() as i64, v.round() as i64);
    let at = |x: i64| -> f32 {
        let mut column: Vec<f32> = (v0 - 10..=v0 + 10)
            .map(|y| img[y as usize * width + x as usize])
            .collect();
        column.sort_by(f32::total_cmp);
        column[10]
    };
    let step = |s: i64| at(u0 + dir * s) - at(u0 + dir * (s + 4));
    (0..reach)
        .max_by(|&a, &b| step(a).total_cmp(&step(b)))
        .expect("reach > 0")
        + 2
}

/// Whether the beads lie inside their bone's shadow in the radiographs themselves, which no
/// calibration or registration enters: for each bead of the radius and ulna clusters in frame
/// `WRIST_FRAME` (default 0) and each view, how far (px and mm at the bead) along its image row
/// toward the bone the radiograph's bone edge lies (the strongest darkening step), and where
/// the model's DRR shadow begins at the bone's pose in `assets/wrist/{radius,ulna}_poses.csv`
/// (0: the bead's pixel is in it). A bead inside a bone lies inside its shadow in every view, so
/// one view with the bead outside puts it outside the bone: asserts that each radius bead lies
/// outside the model's shadow and 5 px or more outside the radiograph's edge in some view (in
/// 0002 all do in both). ~5 s: not ignored.
#[test]
fn wrist_beads_against_edges() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let frame: usize = std::env::var("WRIST_FRAME").map_or(0, |f| f.parse().unwrap());
    let beads = wrist_beads(&study);
    println!(
        "| bone | bead | view | u, v px | radiograph edge px (mm) | model shadow px (mm) | depth in model mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    // Per radius bead, whether some view shows it 5 px or more outside the radiograph's edge:
    // one such view puts it outside the bone.
    let mut outside = vec![false; bead_set(&beads, RADIUS).lab[frame].len()];
    for bone in [RADIUS, ULNA] {
        let csv = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/wrist"))
            .join(format!("{}_poses.csv", short_name(bone)));
        let Ok(table) = read_pose_csv(&csv) else {
            println!("no {} (skipped)", csv.display());
            continue;
        };
        let pose = table.pose(bone, frame).expect("the frame's pose").pose;
        let models = bone_models(&study, &[bone.into()], &BoneModelOptions::default()).unwrap();
        let model = &models[bone];
        let points = &bead_set(&beads, bone).lab[frame];
        // The layout itself (lab mm), to tell a manufactured carrier from beads set by hand.
        println!("{} beads (lab mm): {points:.2?}", short_name(bone));
        let depths = bead_depths(&study, bone, points, &pose);
        for (view, v) in study.views.iter().enumerate() {
            let cam = &v.camera;
            let width = cam.width as usize;
            let xray = v.images.frame(frame).expect("the frame loads");
            let drr = CpuRenderer::new()
                .render_one(model, &pose, cam, Some(Roi::full(cam, 0)))
                .expect("the DRR renders");
            let centre = cam
                .project(pose.apply(model.centroid_ct()))
                .expect("in view");
            for (i, x) in points.iter().enumerate() {
                let p = cam.project(*x).expect("the bead is in view");
                let dir = if centre.x > p.x { 1 } else { -1 };
                let mm = |px: i64| px as f64 * cam.to_camera(*x).z / cam.focal_px().x;

                let shadow = (0..200)
                    .find(|s| {
                        let u = (p.x.round() as i64 + dir * s) as usize;
                        drr.values[p.y.round() as usize * width + u] > 0.0
                    })
                    .unwrap_or(200);
                // Where the bead is in the model's shadow, the strongest step beside it is some
                // edge inside the bones, not the one the bead lies outside of.
                let edge =
                    (shadow > 0).then(|| darkening_edge_px(&xray.data, width, p.x, p.y, dir, 80));
                if bone == RADIUS && edge.is_some_and(|px| px >= 5) {
                    outside[i] = true;
                }
                let edge = edge.map_or("in shadow".into(), |px| format!("{px} ({:.1})", mm(px)));
                println!(
                    "| {} | {} | cam0{} | {:.0}, {:.0} | {edge} | {shadow} ({:.1}) | {:.1} |",
                    short_name(bone),
                    i + 1,
                    view + 1,
                    p.x,
                    p.y,
                    mm(shadow),
                    depths[i]
                );
            }
        }
    }
    assert!(
        outside.iter().all(|&o| o),
        "radius beads outside in some view: {outside:?}"
    );
}
