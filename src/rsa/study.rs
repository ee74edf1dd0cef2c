//! RSA on a loaded [`Study`]: the bone layouts (beads found in the CT, or read from a bead
//! CSV), the bead size in pixels, and the detections of every frame of both views.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use glam::DVec3;

use super::RsaError;
use super::ct_beads::{CtBead, CtBeadSettings, find_ct_beads};
use super::detect::{DetectSettings, bead_diameter_px, detect_beads};
use super::pose::{BoneLayout, FrameObservation};
use crate::error::LoadError;
use crate::model::{Camera, Study};

/// Where the two views' central rays pass closest (lab mm): the middle of the volume both
/// views see, and so the typical depth of the bones. `None` for parallel views.
pub fn beam_crossing(cams: [&Camera; 2]) -> Option<DVec3> {
    let [a, b] = cams.map(|c| c.ray(c.principal_point()));
    a.closest_approach(&b).map(|(x, _)| x)
}

/// The two cameras of a biplane study (views 0 and 1). RSA pairs beads between exactly two
/// views: a study of more (multi-plane) is refused rather than read through two of them.
pub fn study_cameras(study: &Study) -> Result<[&Camera; 2], RsaError> {
    match study.views.as_slice() {
        [a, b] => Ok([&a.camera, &b.camera]),
        _ => Err(RsaError::Setup(format!(
            "RSA pairs the beads of exactly two views; the study has {}",
            study.views.len()
        ))),
    }
}

/// The diameter (px) of a bead `bead_mm` across in each view, at the beams' crossing.
pub fn bead_diameters_px(cams: [&Camera; 2], bead_mm: f64) -> Result<[f64; 2], RsaError> {
    let d = bead_diameters_in_views(&cams, bead_mm)?;
    Ok([d[0], d[1]])
}

/// The diameter (px) of a bead `bead_mm` across in each of `cams` (two or more), at the
/// crossing of the first two views' central rays.
pub fn bead_diameters_in_views(cams: &[&Camera], bead_mm: f64) -> Result<Vec<f64>, RsaError> {
    let bad =
        || RsaError::Setup("the views' central rays do not cross in front of every source".into());
    let [a, b, ..] = cams else {
        return Err(RsaError::Setup(format!(
            "bead sizes need two views, {} given",
            cams.len()
        )));
    };
    let at = beam_crossing([a, b]).ok_or_else(bad)?;
    cams.iter()
        .map(|c| bead_diameter_px(c, bead_mm, at).ok_or_else(bad))
        .collect()
}

/// The layouts of `bones` from the beads in the study's CT, each bead assigned to a bone by
/// the labels, and every bead found. Each bone needs at least three beads.
pub fn layouts_from_ct(
    study: &Study,
    bones: &[String],
    settings: &CtBeadSettings,
) -> Result<(Vec<BoneLayout>, Vec<CtBead>), RsaError> {
    let ct = study.ct.as_ref().ok_or_else(|| {
        RsaError::Setup("the study has no CT to find the beads in; give a bead CSV".into())
    })?;
    let beads = find_ct_beads(ct, study.labels.as_ref(), settings);
    let layouts = bones
        .iter()
        .map(|bone| BoneLayout {
            bone: bone.clone(),
            beads_ct: beads
                .iter()
                .filter(|b| b.bone.as_deref() == Some(bone.as_str()))
                .map(|b| b.centre_ct)
                .collect(),
        })
        .collect();
    Ok((check_layouts(layouts, "the CT")?, beads))
}

/// The layouts of `bones` from a bead CSV with header `bead,bone,x_mm,y_mm,z_mm` (CT frame,
/// mm; the demo's `beads_ct.csv`). Each bone needs at least three beads.
pub fn read_layout_csv(path: &Path, bones: &[String]) -> Result<Vec<BoneLayout>, RsaError> {
    let bad = |reason: String| RsaError::Load(LoadError::format(path, reason));
    let bytes = std::fs::read(path).map_err(|e| LoadError::read(path, e))?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let header = reader
        .headers()
        .map_err(|e| bad(format!("cannot read the header: {e}")))?;
    let expected = ["bead", "bone", "x_mm", "y_mm", "z_mm"];
    if header.iter().take(5).ne(expected) {
        return Err(bad(format!(
            "header must start with {}; found {}",
            expected.join(","),
            header.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let mut by_bone: BTreeMap<String, Vec<DVec3>> = BTreeMap::new();
    for (n, record) in reader.records().enumerate() {
        let line = n + 2;
        let record = record.map_err(|e| bad(format!("line {line}: {e}")))?;
        let mut xyz = [0.0; 3];
        for (a, v) in xyz.iter_mut().enumerate() {
            let text = record.get(2 + a).unwrap_or("");
            *v = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad(format!(
                        "line {line}: {} {text:?} is not a number",
                        expected[2 + a]
                    ))
                })?;
        }
        let bone = record.get(1).unwrap_or("").to_string();
        by_bone
            .entry(bone)
            .or_default()
            .push(DVec3::from_array(xyz));
    }
    let layouts = bones
        .iter()
        .map(|bone| BoneLayout {
            bone: bone.clone(),
            beads_ct: by_bone.get(bone).cloned().unwrap_or_default(),
        })
        .collect();
    check_layouts(layouts, &path.display().to_string())
}

/// Refuses layouts with fewer than three beads (no pose can come from them).
fn check_layouts(layouts: Vec<BoneLayout>, source: &str) -> Result<Vec<BoneLayout>, RsaError> {
    let short: Vec<String> = layouts
        .iter()
        .filter(|l| l.beads_ct.len() < 3)
        .map(|l| format!("{} ({})", l.bone, l.beads_ct.len()))
        .collect();
    if short.is_empty() {
        Ok(layouts)
    } else {
        Err(RsaError::Setup(format!(
            "fewer than 3 beads found in {source} for: {}",
            short.join(", ")
        )))
    }
}

/// Detects the beads, `diameters_px` across in views 0 and 1, in `frames` of the study.
/// `progress` gets the number of frames done and the total.
pub fn observe_frames(
    study: &Study,
    frames: Range<usize>,
    diameters_px: [f64; 2],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<FrameObservation>, RsaError> {
    study_cameras(study)?;
    let total = frames.len();
    let mut out = Vec::with_capacity(total);
    for f in frames {
        let detections = [0, 1].map(|v| -> Result<_, RsaError> {
            let image = study.views[v].images.frame(f)?;
            Ok(detect_beads(
                &image.data,
                image.width as usize,
                image.height as usize,
                &DetectSettings::for_diameter(diameters_px[v]),
            ))
        });
        let [a, b] = detections;
        out.push(FrameObservation {
            time_s: [study.frame_time_s(0, f), study.frame_time_s(1, f)],
            detections: [a?, b?],
        });
        progress(out.len(), total);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::xray::InMemoryFrames;
    use crate::model::{View, XraySequence};

    /// A 256 px camera 900 mm from the origin looking along `forward`, focal `f` px.
    fn camera(forward: DVec3, f: f64) -> Camera {
        Camera::aimed(-forward.normalize() * 900.0, forward, DVec3::Z, f, 256).unwrap()
    }

    #[test]
    fn bead_sizes_come_for_every_view_and_rsa_wants_exactly_two() {
        let cams = [
            camera(DVec3::Y, 1400.0),
            camera(DVec3::X, 1400.0),
            camera(DVec3::X + DVec3::Y, 2800.0),
        ];
        // The first two central rays cross at the origin, 900 mm from every source.
        let d = bead_diameters_in_views(&cams.each_ref(), 1.0).unwrap();
        assert_eq!(d.len(), 3);
        assert!((d[0] - 1400.0 / 900.0).abs() < 1e-9, "{d:?}");
        assert!((d[2] - 2.0 * d[1]).abs() < 1e-9, "{d:?}");
        let study = Study {
            name: "three views".into(),
            frame_rate_hz: 10.0,
            ct: None,
            labels: None,
            bones: Vec::new(),
            views: cams
                .iter()
                .enumerate()
                .map(|(i, &camera)| View {
                    name: format!("view{i}"),
                    camera,
                    time_offset_s: 0.0,
                    images: XraySequence::new(Box::new(InMemoryFrames(Vec::new())), 1),
                })
                .collect(),
            source: None,
            landmarks: None,
        };
        let err = study_cameras(&study).unwrap_err().to_string();
        assert!(
            err.contains("exactly two views") && err.contains("has 3"),
            "{err}"
        );
    }
}
