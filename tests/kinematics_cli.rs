//! `biplane kinematics` and `biplane multict` as library calls on a synthetic trial with
//! exact answers: a right elbow flexing 0 -> 90 degrees over 4.8 s at 12.5 frames/s while the
//! radial head dislocates 17 mm posteriorly during [1.3, 1.5] s and reduces during
//! [3.5, 3.7] s.

use std::path::Path;

use biplane::cli::kinematics::{format_kinematics, in_file};
use biplane::cli::multict::format_multict;
use biplane::io::pose_csv::{PoseRecord, PoseTable};
use biplane::kinematics::landmarks::{
    EL, EM, GH, HUMERUS, RADIAL_HEAD_CENTRE, RADIUS, RS, ULNA, US,
};
use biplane::kinematics::multict_report::{MultiCtOptions, format_multict_csv, multict};
use biplane::kinematics::report::{
    KinematicsOptions, Pair, format_kinematics_csv, kinematics, write_kinematics_csv,
};
use biplane::kinematics::{FrameDefinition, LandmarkSet};
use biplane::model::{Pose, Study};
use glam::DVec3;

const FPS: f64 = 12.5;
const FRAMES: usize = 60;

/// Landmarks of a right arm in anatomical position in an LPS CT (+x medial, +y posterior,
/// +z proximal), elbow flexion axis along x through the origin.
fn landmarks() -> LandmarkSet {
    let mut set = LandmarkSet::default();
    set.pick(HUMERUS, GH, DVec3::new(0.0, 0.0, 300.0));
    set.pick(HUMERUS, EL, DVec3::new(-30.0, 0.0, 0.0));
    set.pick(HUMERUS, EM, DVec3::new(30.0, 0.0, 0.0));
    set.pick(RADIUS, RS, DVec3::new(-30.0, 0.0, -250.0));
    set.pick(RADIUS, RADIAL_HEAD_CENTRE, DVec3::new(-15.0, 0.0, -20.0));
    set.pick(ULNA, US, DVec3::new(20.0, 0.0, -250.0));
    set
}

fn smoothstep(t: f64, t0: f64) -> f64 {
    let u = ((t - t0) / 0.2).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

fn flexion_deg(t: f64) -> f64 {
    90.0 * t / 4.8
}

/// Humerus at rest in the lab (= CT); ulna flexed about the axis; radius flexed too, its
/// head dislocated 17 mm posteriorly (CT +y) in and out.
fn poses() -> PoseTable {
    let mut table = PoseTable::default();
    for f in 0..FRAMES {
        let t = f as f64 / FPS;
        // Flexion turns the forearm's anterior face towards proximal: about -x (humerus +Z).
        let flex = Pose::rotation_about(-DVec3::X, flexion_deg(t).to_radians(), DVec3::ZERO);
        let out = smoothstep(t, 1.3) - smoothstep(t, 3.5);
        let radius = flex.then_after(&Pose::from_translation(DVec3::new(0.0, 17.0 * out, 0.0)));
        for (bone, pose) in [(HUMERUS, Pose::IDENTITY), (ULNA, flex), (RADIUS, radius)] {
            table.rows.push(PoseRecord {
                frame: f,
                time_s: t,
                bone: bone.into(),
                pose,
                extra: vec![],
            });
        }
    }
    table
}

fn study() -> Study {
    Study {
        name: "synthetic".into(),
        frame_rate_hz: FPS,
        ct: None,
        labels: None,
        bones: Vec::new(),
        views: Vec::new(),
        source: None,
        landmarks: None,
    }
}

#[test]
fn kinematics_reports_angles_point_pronation_and_events() {
    let options = KinematicsOptions {
        pair: Pair::parse("ulna:humerus").unwrap(),
        smooth_hz: Some(2.0),
        ..KinematicsOptions::default()
    };
    let report = kinematics(&study(), &landmarks(), &poses(), &options).unwrap();
    assert_eq!(report.frames, FRAMES);
    assert_eq!(report.reference_frame, FrameDefinition::Isb);
    assert_eq!(report.point, "origin");
    // The ulna's Y runs from US to EM, 2.29 degrees medial: a valgus carrying angle.
    let carrying = -(10.0f64 / 250.0).atan().to_degrees();
    for r in &report.rows {
        assert!(
            (r.flexion_deg - flexion_deg(r.time_s)).abs() < 1e-9,
            "{r:?}"
        );
        assert!((r.varus_deg - carrying).abs() < 1e-9, "{r:?}");
        assert!(r.rotation_deg.abs() < 1e-9, "{r:?}");
        // Radius and ulna move together apart from a translation: no pronation.
        assert!(r.pronation_deg.unwrap().abs() < 1e-9, "{r:?}");
    }
    // The ulna's origin (US) in the humerus frame at full flexion comes up anterior.
    let last = report.rows.last().unwrap();
    assert!(last.origin_mm[0] > 240.0, "{last:?}");
    assert!(report.events.is_empty(), "the ulna does not dislocate");
    let smooth = report.smoothed.as_ref().unwrap();
    assert!((smooth[30].flexion_deg - report.rows[30].flexion_deg).abs() < 1e-3);

    let csv = format_kinematics_csv(&report);
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("frame,time_s,flexion_deg,varus_deg,rotation_deg,origin_x_mm"));
    assert!(header.ends_with("pronation_deg_smooth"), "{header}");
    assert_eq!(csv.lines().count(), FRAMES + 1);
    let summary = format_kinematics(&report);
    assert!(summary.contains("no events"), "{summary}");
    // Plain words, not Rust's debug form of the frame definitions and the point's source.
    assert!(summary.contains("anatomical frames: "), "{summary}");
    assert!(
        !summary.contains('{') && !summary.contains("Some("),
        "{summary}"
    );
    let dir = tempfile::tempdir().unwrap();
    write_kinematics_csv(&dir.path().join("k.csv"), &report).unwrap();

    // Radial head relative to the humerus: the dislocation and the reduction are found.
    let report = kinematics(
        &study(),
        &landmarks(),
        &poses(),
        &KinematicsOptions::default(),
    )
    .unwrap();
    assert_eq!(report.point, RADIAL_HEAD_CENTRE);
    assert_eq!(report.events.len(), 2, "{:?}", report.events);
    let (out, back) = (report.events[0], report.events[1]);
    assert!(out.start_s >= 1.2 && out.end_s <= 1.6, "{out:?}");
    // 17 mm posterior, less the 1.6 mm the head moves anteriorly by flexion meanwhile.
    assert!((out.displacement_mm - 15.4).abs() < 0.2, "{out:?}");
    assert!(back.start_s >= 3.4 && back.end_s <= 3.8, "{back:?}");
}

#[test]
fn multict_misses_the_dislocation_between_key_frames() {
    let report = multict(&landmarks(), &poses(), &MultiCtOptions::default()).unwrap();
    assert_eq!(report.key_frames, vec![0, 15, 30, 45, 59]);
    assert_eq!(report.events_tracked.len(), 2);
    assert!(
        report.events_multict.is_empty(),
        "{:?}",
        report.events_multict
    );
    assert!(
        report.max_deviation_mm >= 10.0,
        "{}",
        report.max_deviation_mm
    );
    assert!((1.2..2.4).contains(&report.max_deviation_s), "{report:?}");
    // On key frames the two methods agree exactly.
    for s in report
        .samples
        .iter()
        .filter(|s| report.key_frames.contains(&s.frame))
    {
        assert!(s.deviation_mm < 1e-9, "{s:?}");
    }
    let json = serde_json::to_value(&report).unwrap();
    for key in ["max_deviation_mm", "events_tracked", "events_multict"] {
        assert!(json.get(key).is_some(), "{key} missing from {json}");
    }
    assert!(
        json["events_tracked"][0]["displacement_mm"]
            .as_f64()
            .unwrap()
            > 15.0
    );
    assert!(
        format_multict_csv(&report)
            .lines()
            .nth(1)
            .unwrap()
            .ends_with(",1")
    );
    assert!(format_multict(&report).contains("multiple CT:\n  no events"));

    let bad = MultiCtOptions {
        key_frames: Some(vec![0, 99]),
        ..MultiCtOptions::default()
    };
    let err = multict(&landmarks(), &poses(), &bad).unwrap_err();
    assert!(err.to_string().contains("99"), "{err}");
    // The command names the pose file the frames are missing from.
    let err = in_file(Path::new("p.csv"))(err);
    assert!(
        err.to_string().contains("p.csv") && err.to_string().contains("99"),
        "{err}"
    );
    let pair = MultiCtOptions {
        pair: Pair::parse("scaphoid:humerus").unwrap(),
        ..MultiCtOptions::default()
    };
    let err = multict(&landmarks(), &poses(), &pair).unwrap_err();
    assert!(err.to_string().contains("scaphoid"), "{err}");
    assert!(Pair::parse("radius").is_err() && Pair::parse("ulna:ulna").is_err());
}
