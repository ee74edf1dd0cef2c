//! The registration DRR of the demo phantom at its true pose lines up with the simulated
//! X-rays: gradient correlation is high at the truth and much lower 5 mm / 5 degrees away.
//! (The simulator renders the continuous phantom with another model; only its files are read.)

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use biplane::drr::{BoneModelOptions, CpuRenderer};
use biplane::io::pose_csv::read_pose_csv;
use biplane::io::study_file::load_study;
use biplane::metric::Similarity;
use biplane::optim::PoseParameters;
use biplane::phantom::{DemoOptions, DemoSize, DemoSummary, Trial, write_demo};
use biplane::track::preprocess::{PreprocessOptions, Preprocessed};
use biplane::track::run::perturb;
use biplane::track::{Objective, bone_models, simultaneous_views};

/// The small demo of `trial`, written into a temporary directory (kept while it lives).
fn small_demo(trial: Trial) -> (tempfile::TempDir, DemoSummary) {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_demo(
        dir.path(),
        &DemoOptions::new(trial, DemoSize::Small, 1),
        &mut |_, _| {},
    )
    .unwrap();
    (dir, summary)
}

#[test]
fn demo_drr_matches_the_xray_at_the_truth_only() {
    // PLRI: the humerus does not move, so both views see it at the same pose.
    let (dir, summary) = small_demo(Trial::PlriDislocation);
    let study = load_study(&summary.study_file).unwrap();
    let truth = read_pose_csv(&dir.path().join("truth.csv")).unwrap();
    let renderer = CpuRenderer::new();
    let frame = 5;
    let images: Vec<Preprocessed> = study
        .views
        .iter()
        .map(|v| {
            Preprocessed::new(
                &v.images.frame(frame).unwrap(),
                1,
                &PreprocessOptions::default(),
            )
        })
        .collect();
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    {
        let bone = "humerus";
        let models =
            bone_models(&study, &[bone.to_string()], &BoneModelOptions::default()).unwrap();
        let model = &models[bone];
        let pose = truth.pose(bone, frame).unwrap().pose;
        let params = PoseParameters::new(pose, model.centroid_ct());
        let mut objective = Objective::new(
            model,
            &renderer,
            &views,
            params,
            0,
            Similarity::GradientCorrelation,
            24.0,
        )
        .unwrap();
        let at_truth = objective.similarities(&[pose]).unwrap();
        let mut offsets = Vec::new();
        for seed in 0..6 {
            let off = perturb(&pose, model.centroid_ct(), 5.0, 5.0, seed);
            offsets.push(objective.similarities(&[off]).unwrap());
        }
        println!("{bone}: GC at truth {at_truth:?}, at 5 deg / 5 mm {offsets:?}");
        for (v, gc) in at_truth.iter().enumerate() {
            // The ROI also holds the other bones and the skin edges, which a one-bone DRR lacks,
            // so GC stays well below 1 even at the truth (0.43 / 0.33 measured on AP / LAT).
            assert!(*gc > 0.3, "{bone} view {v}: GC {gc} at the truth");
            let worst = offsets
                .iter()
                .map(|o| o[v])
                .fold(f64::NEG_INFINITY, f64::max);
            let mean = offsets.iter().map(|o| o[v]).sum::<f64>() / offsets.len() as f64;
            assert!(
                worst < gc - 0.05,
                "{bone} view {v}: {worst} offset vs {gc} truth"
            );
            assert!(
                mean < gc - 0.15,
                "{bone} view {v}: mean {mean} offset vs {gc} truth"
            );
        }
    }
}

/// With beads in the CT, the tracker takes them out of both sides of the match: the bone
/// models lose their steel, and the frames are changed only around the projected beads.
#[test]
fn tracking_removes_the_demo_beads_from_models_and_frames() {
    use biplane::drr::CpuRenderer;
    use biplane::track::RegistrationSettings;
    use biplane::track::context::{TrackContext, load_frame};

    let (dir, summary) = small_demo(Trial::PhantomRotation);
    let study = load_study(&summary.study_file).unwrap();
    let bones = ["radius".to_string(), "ulna".to_string()];
    let peak = |inpaint_beads: bool| {
        let options = BoneModelOptions {
            inpaint_beads,
            ..BoneModelOptions::default()
        };
        let models = bone_models(&study, &bones, &options).unwrap();
        let m = &models["radius"];
        (
            m.volume().data.iter().copied().fold(0.0f32, f32::max),
            models,
        )
    };
    let (with_steel, _) = peak(false);
    let (clean, models) = peak(true);
    // Steel is 30000 HU, cortical bone 350 HU, but a 1.5 mm bead shares its coarse voxels
    // with bone in the small demo CT (partial volume): its peak reads ~8x cortical bone. The
    // clean model holds nothing above bone (plus CT noise).
    let cortical = biplane::drr::bone_model::hu_to_mu(350.0);
    assert!(with_steel > 4.0 * clean, "peak {with_steel} vs {clean}");
    assert!(
        clean < 1.5 * cortical,
        "clean peak {clean} vs bone {cortical}"
    );

    let renderer = CpuRenderer::new();
    let settings = RegistrationSettings::for_image_width(256);
    let frames = |inpaint_beads: bool| {
        let options = PreprocessOptions {
            inpaint_beads,
            ..PreprocessOptions::default()
        };
        let ctx = TrackContext::new(&study, &models, &renderer, &settings, options);
        assert_eq!(ctx.removes_beads(), inpaint_beads);
        load_frame(&ctx, 0).unwrap()
    };
    let (raw, filled) = (frames(false), frames(true));
    let beads = std::fs::read_to_string(dir.path().join("beads_truth.csv")).unwrap();
    for (v, view) in study.views.iter().enumerate() {
        let expected: Vec<_> = beads
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|f| f[0] == "0" && f[1] == view.name)
            .filter_map(|f| {
                let x = glam::DVec3::new(
                    f[3].parse().unwrap(),
                    f[4].parse().unwrap(),
                    f[5].parse().unwrap(),
                );
                view.camera.project(x)
            })
            .collect();
        let (a, b) = (&raw[v].levels[0], &filled[v].levels[0]);
        let mut changed = 0;
        for (i, (p, q)) in a.values.iter().zip(&b.values).enumerate() {
            if (p - q).abs() > 1e-6 {
                changed += 1;
                let px = glam::DVec2::new((i % a.width) as f64, (i / a.width) as f64);
                let near = expected
                    .iter()
                    .map(|e| e.distance(px))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    near < 5.0,
                    "view {v}: pixel {px} changed, {near:.1} px from any bead"
                );
            }
        }
        assert!(changed > 0, "view {v}: no bead filled");
    }
}

#[test]
fn the_cost_scan_finds_the_long_axis_turn_the_weakest_and_the_translations_unbiased() {
    use biplane::track::RegistrationSettings;
    use biplane::validation::scan::{ScanConfig, run_scan};
    use biplane::validation::truth_frame::{DemoFrame, OtherBones};
    let (_dir, summary) = small_demo(Trial::PhantomRotation);
    let config = ScanConfig {
        demo: DemoFrame {
            bone: "radius".into(),
            frame: 0,
            others: OtherBones::Truth,
            preprocess: PreprocessOptions::default(),
        },
        step: 2.0,
        level: Some(0),
        start_turn_deg: 0.0,
    };
    let scan = run_scan(
        &summary.study_file,
        &config,
        &RegistrationSettings::for_image_width(256),
        &CpuRenderer::new(),
    )
    .unwrap();
    let rows = &scan.cuts;
    let dofs: Vec<&str> = rows.iter().map(|r| r.dof.as_str()).collect();
    assert_eq!(
        dofs,
        [
            "rot_long",
            "rot_mid",
            "rot_short",
            "tr_long",
            "tr_mid",
            "tr_short"
        ]
    );
    for r in rows {
        println!("{r:?}");
        assert_eq!(r.rise_per_view.len(), 2);
        assert!((r.rise - r.rise_per_view.iter().sum::<f64>()).abs() < 1e-12);
    }
    // A slender bone's turn about its own axis moves its outline least.
    let rise = |d: &str| rows.iter().find(|r| r.dof == d).unwrap().rise;
    assert!(rise("rot_long") < 0.2 * rise("rot_mid").min(rise("rot_short")));
    // The translations are well seen and their minima lie within a millimetre of the truth.
    for r in &rows[3..] {
        assert!(r.rise > 0.002, "{r:?}");
        let m = r.minimum_at.unwrap();
        assert!(m.abs() < 1.0, "{r:?}");
    }
    // A registration from the truth stays near it (the cost's own minimum, all DOFs free).
    let m = &scan.minimum;
    println!("{m:?}");
    // Measured on the small phantom-rotation demo (seed 1), radius frame 0: 0.43 deg (0.35
    // of it about the long axis, 0.23 across), 0.51 mm. The bounds are about twice that.
    assert!(m.translation_mm < 1.0 && m.rotation_deg < 1.0, "{m:?}");
    // The weak long-axis turn, and the rest of the rotation (across the axis, well seen),
    // each bounded on its own.
    let across_deg = (m.rotation_deg.powi(2) - m.long_axis_deg.powi(2))
        .max(0.0)
        .sqrt();
    println!("across the long axis: {across_deg:.3} deg");
    assert!(m.long_axis_deg.abs() < 0.8, "{m:?}");
    assert!(
        across_deg < 0.5,
        "{across_deg} deg across the long axis: {m:?}"
    );
}

#[test]
fn the_capture_bench_counts_the_trials_it_missed_and_names_their_seeds() {
    use biplane::cli::capture::format_capture;
    use biplane::track::RegistrationSettings;
    use biplane::validation::capture::{
        CAPTURE_TOLERANCE, CaptureConfig, CaptureStart, run_capture,
    };
    use biplane::validation::truth_frame::{DemoFrame, OtherBones};
    let (_dir, summary) = small_demo(Trial::PhantomRotation);
    let config = CaptureConfig {
        start: CaptureStart::Perturb,
        demo: DemoFrame {
            bone: "ulna".into(),
            frame: 3,
            others: OtherBones::Truth,
            preprocess: PreprocessOptions::default(),
        },
        sizes: vec![3.0],
        seeds: vec![1, 2, 3],
    };
    let mut calls = Vec::new();
    let rows = run_capture(
        &summary.study_file,
        &config,
        &RegistrationSettings::for_image_width(256),
        &CpuRenderer::new(),
        &mut |done, total| calls.push((done, total)),
    )
    .unwrap();
    println!("{}", format_capture(&rows, &config.start));
    assert_eq!(calls, [(1, 3), (2, 3), (3, 3)]);
    let row = &rows[0];
    assert_eq!(row.trials, 3);
    assert_eq!(row.captured + row.missed.len(), 3);
    // A 3 deg / 3 mm start is well inside the reach of the first-frame search.
    assert!(row.captured >= 2, "{row:?}");
    for m in &row.missed {
        assert!((1..=3).contains(&m.seed), "{m:?}");
        assert!(
            !(m.deg < CAPTURE_TOLERANCE && m.mm < CAPTURE_TOLERANCE),
            "{m:?}"
        );
    }
    assert!(row.median_deg < CAPTURE_TOLERANCE && row.median_mm < CAPTURE_TOLERANCE);
}

#[test]
fn the_capture_bench_runs_the_first_pose_search_from_clicks_at_each_offset() {
    use biplane::cli::capture::format_capture;
    use biplane::track::RegistrationSettings;
    use biplane::track::init::InitOptions;
    use biplane::validation::capture::{
        CAPTURE_TOLERANCE, CaptureConfig, CaptureStart, run_capture,
    };
    use biplane::validation::truth_frame::{DemoFrame, OtherBones};
    let (_dir, summary) = small_demo(Trial::PhantomRotation);
    let config = CaptureConfig {
        start: CaptureStart::Assisted(InitOptions::default()),
        demo: DemoFrame {
            bone: "radius".into(),
            frame: 2,
            others: OtherBones::Left,
            preprocess: PreprocessOptions::default(),
        },
        sizes: vec![0.0, 60.0],
        seeds: vec![1],
    };
    let rows = run_capture(
        &summary.study_file,
        &config,
        &RegistrationSettings::for_image_width(256),
        &CpuRenderer::new(),
        &mut |_, _| {},
    )
    .unwrap();
    let table = format_capture(&rows, &config.start);
    println!("{table}");
    assert_eq!(rows.len(), 2);
    assert!(table.contains("60.0 px off"), "{table}");
    for row in &rows {
        assert_eq!(row.trials, 1);
        // The searches do not count objective evaluations: none is claimed.
        assert_eq!(row.evaluations, None);
        assert!(row.seconds > 0.0, "{row:?}");
    }
    // 60 px of a 1024 px view is 15 px here: either found, or missed with its errors or the
    // search's reason for refusing the clicks.
    for m in &rows[1].missed {
        assert!(
            m.refused.is_some() || (m.deg.is_finite() && m.mm.is_finite()),
            "{m:?}"
        );
    }
    // A click at the bone's projected centroid finds it (the search then registers it).
    let at = &rows[0];
    assert_eq!(at.captured, 1, "{at:?}");
    assert!(at.median_deg < CAPTURE_TOLERANCE && at.median_mm < CAPTURE_TOLERANCE);
}

#[test]
fn other_bones_registered_from_the_truth_explain_the_frame_about_as_well_and_stay_near_it() {
    use biplane::track::RegistrationSettings;
    use biplane::validation::truth_frame::{DemoFrame, OtherBones, Pyramid, TruthFrame};
    // Variant 2 writes cameras off by its calibration error (compensated at the isocentre, as
    // a calibration fit leaves it): the other bones registered from their truth move to where
    // those cameras see them, a little, and explain the radius's frame about as well as at
    // the truth (with an uncompensated 0.1-0.3 deg error they explained it better: 1.10
    // against 1.46; here 1.075 against 1.059).
    let dir = tempfile::tempdir().unwrap();
    let options = DemoOptions {
        variant: 2,
        frames: Some(2),
        ..DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1)
    };
    let summary = write_demo(dir.path(), &options, &mut |_, _| {}).unwrap();
    let settings = RegistrationSettings::for_image_width(256);
    let renderer = CpuRenderer::new();
    let cost_at_truth = |others: OtherBones| {
        let demo = DemoFrame {
            bone: "radius".into(),
            frame: 0,
            others,
            preprocess: PreprocessOptions::default(),
        };
        let setup = TruthFrame::load(
            &summary.study_file,
            &demo,
            &settings,
            &renderer,
            Pyramid::Registration,
        )
        .unwrap();
        let placed = setup.others();
        assert_eq!(placed.len(), 2);
        assert!(
            placed.iter().all(|v| v.len() == 2),
            "humerus and ulna in each view"
        );
        let views = setup.views(&placed);
        let params = PoseParameters::new(setup.truth, setup.pivot_ct);
        let mut objective = Objective::new(
            setup.model(),
            &renderer,
            &views,
            params,
            0,
            settings.similarity,
            settings.roi_margin_px,
        )
        .unwrap();
        let centroids: Vec<_> = placed[0]
            .iter()
            .map(|(m, p)| p.apply(m.centroid_ct()))
            .collect();
        (objective.costs(&[vec![0.0; 6]]).unwrap()[0], centroids)
    };
    let (truth_cost, at_truth) = cost_at_truth(OtherBones::Truth);
    let (registered_cost, registered) = cost_at_truth(OtherBones::Registered);
    println!(
        "radius cost at its truth: others at the truth {truth_cost:.4}, registered {registered_cost:.4}"
    );
    assert!(
        registered_cost < truth_cost * 1.05,
        "{registered_cost} {truth_cost}"
    );
    // The registered poses moved (the calibration error), but not far.
    for (a, b) in at_truth.iter().zip(&registered) {
        let shift = a.distance(*b);
        assert!(shift > 1e-3 && shift < 10.0, "{shift} mm");
    }
}
