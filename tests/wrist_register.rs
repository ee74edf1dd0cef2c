//! 2D-3D registration of the radius on the real Autoscoper wrist trial (issue 5 real-data goal,
//! issue 8 comparison with RSA). The start pose is `assets/wrist/radius_start.csv` (how it was
//! found: `assets/wrist/README.md`; `wrist_radius_start_search` reproduces the search).
//! `cargo test --release --test wrist_register -- --ignored --nocapture` prints the table of
//! ten starts 3 deg / 3 mm away and writes the overlays `screenshots/wrist-radius-cam0{1,2}.png`.
//! Skips without the shared data.

mod common;

use std::path::{Path, PathBuf};

use biplane::cli::drr::overlay_rgb;
use biplane::cli::open::open_study;
use biplane::cli::track::{Init, RegisterReport, run_register};
use biplane::drr::{BoneModel, BoneModelOptions, CpuRenderer, DrrRenderer, Roi, default_roi};
use biplane::model::{Pose, Study};
use biplane::track::{RegistrationSettings, bone_models};

const RADIUS: &str = "rad_dcm_cropped";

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
    let c = model.centroid_ct();
    (
        a.rotation_angle_to_deg(&b),
        (a.apply(c) - b.apply(c)).length(),
    )
}

/// The settings of the table: the coarse level 3 only (220 px of the 1760 px frames), so that
/// ten widened runs fit in minutes on two shared cores.
fn wrist_settings() -> RegistrationSettings {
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
    let settings = RegistrationSettings {
        levels: vec![3],
        ..RegistrationSettings::default()
    };
    let a = register_seed(&cfg, 0, 1, &settings);
    let b = register_seed(&cfg, 0, 2, &settings);
    let (deg, mm) = apart(&models[RADIUS], &a.pose, &b.pose);
    println!(
        "costs {:.4} / {:.4}, {:.1} / {:.1} s, apart {deg:.3} deg {mm:.3} mm",
        a.cost, b.cost, a.seconds, b.seconds
    );
    assert!(deg < 0.5 && mm < 0.5, "{deg} deg, {mm} mm apart");
}

#[test]
#[ignore]
fn wrist_radius_ten_starts_table() {
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let models = bone_models(&study, &[RADIUS.into()], &BoneModelOptions::default()).unwrap();
    let model = &models[RADIUS];
    let settings = wrist_settings();
    let frame = 0;
    let runs: Vec<RegisterReport> = (1..=10)
        .map(|seed| {
            let r = register_seed(&cfg, frame, seed, &settings);
            println!("seed {seed}: cost {:.4}, {:.1} s", r.cost, r.seconds);
            r
        })
        .collect();
    let best = runs
        .iter()
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .unwrap();
    println!("| seed | cost | evaluations | s | deg from best | mm from best | converged |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let mut converged = 0;
    for (i, r) in runs.iter().enumerate() {
        let (deg, mm) = apart(model, &r.pose, &best.pose);
        let ok = deg < 0.5 && mm < 0.5;
        converged += usize::from(ok);
        println!(
            "| {} | {:.4} | {} | {:.1} | {deg:.2} | {mm:.2} | {ok} |",
            i + 1,
            r.cost,
            r.evaluations,
            r.seconds
        );
    }
    println!("converged to the best-cost pose within 0.5 deg / 0.5 mm: {converged} of 10");
    let pose = Pose::from_row_major(&best.pose).unwrap();
    // Where the best pose is wanted as a new start (how radius_start.csv was locked in).
    if let Some(out) = std::env::var_os("WRIST_BEST") {
        use biplane::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
        let record = PoseRecord {
            frame,
            time_s: 0.0,
            bone: RADIUS.into(),
            pose,
            extra: vec![],
        };
        let table = PoseTable {
            extra_columns: vec![],
            rows: vec![record],
        };
        write_pose_csv(Path::new(&out), &table).unwrap();
    }
    for view in 0..2 {
        let path = PathBuf::from(format!(
            "{}/screenshots/wrist-radius-cam0{}.png",
            env!("CARGO_MANIFEST_DIR"),
            view + 1
        ));
        save_overlay(&study, model, &pose, view, frame, 120.0, &path);
    }
}

/// The coarse search behind `assets/wrist/radius_start.csv`: the shaft axis triangulated from
/// hand-picked pixels (`WRIST_AT`), twelve rolls about it, each registered with a wide ROI.
#[test]
#[ignore]
fn wrist_radius_start_search() {
    use biplane::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
    use biplane::io::tiff_stack::load_tiff_stack;
    use biplane::rsa::study::study_cameras;
    use biplane::rsa::triangulate;
    use biplane::track::preprocess::PreprocessOptions;
    use biplane::track::tracker::load_frame;
    use biplane::track::{TrackContext, register, simultaneous_views};
    use glam::{DMat3, DVec2, DVec3};
    let Some(cfg) = trial() else { return };
    let study = open_study(&cfg).unwrap();
    let bone = std::env::var("WRIST_BONE").unwrap_or(RADIUS.into());
    let mut models = bone_models(
        &study,
        std::slice::from_ref(&bone),
        &BoneModelOptions::default(),
    )
    .unwrap();
    if let Ok(flip) = std::env::var("WRIST_FLIP") {
        let flip = [0, 1, 2].map(|a| flip.contains(&a.to_string()));
        let file = cfg.with_file_name(format!("Models/{bone}.tif"));
        let v = load_tiff_stack(&file, DVec3::new(0.39625, 0.39625, 0.625), flip).unwrap();
        models.insert(
            bone.clone(),
            BoneModel::from_raw_volume(&v, 0.02 / 1000.0, &BoneModelOptions::default()).unwrap(),
        );
    }
    let model = &models[&bone];
    let c = model.centroid_ct();
    // Pixels (cam01 u, v, cam02 u, v) on the shaft axis: distal then proximal; CT z of the first.
    let f: Vec<f64> = std::env::var("WRIST_AT")
        .unwrap()
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let frame = f[9] as usize;
    let cams = study_cameras(&study).unwrap();
    let (p1, d1) = triangulate(cams, DVec2::new(f[0], f[1]), DVec2::new(f[2], f[3])).unwrap();
    let (p2, d2) = triangulate(cams, DVec2::new(f[4], f[5]), DVec2::new(f[6], f[7])).unwrap();
    println!("axis points {p1:?} ({d1:.2} mm) {p2:?} ({d2:.2} mm)");
    let axis = (p2 - p1).normalize();
    let renderer = CpuRenderer::new();
    let settings = RegistrationSettings {
        levels: vec![3, 2],
        sigma: 6.0,
        bound: 25.0,
        population: Some(16),
        roi_margin_px: 150.0,
        ..RegistrationSettings::default()
    };
    let ctx = TrackContext::new(
        &study,
        &models,
        &renderer,
        &settings,
        PreprocessOptions::default(),
    );
    let images = load_frame(&ctx, frame).unwrap();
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
            "roll {:>3}: cost {:.4} ({} evals, {:.1} s) moved {:.1} deg {:.1} mm",
            k * 30,
            reg.cost,
            reg.evaluations,
            t0.elapsed().as_secs_f64(),
            pose.rotation_angle_to_deg(&reg.pose),
            (pose.apply(c) - reg.pose.apply(c)).length()
        );
        if best.as_ref().is_none_or(|(b, _)| reg.cost < *b) {
            best = Some((reg.cost, reg.pose));
        }
    }
    let (cost, pose) = best.unwrap();
    println!("best cost {cost:.4}");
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
