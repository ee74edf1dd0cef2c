//! The smoother on files, what `biplane smooth`, `track --smooth` and `kinematics
//! --smooth-poses` run: a study's bone models give each bone's centroid and principal axes
//! (the default tracking models, whose axes the standard deviations are about), a pose CSV
//! gives the trajectories, and the smoothed table goes to a new CSV, written atomically,
//! never over its input. Errors name the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DMat3;

use super::{BoneGeometry, SmoothOptions, SmoothReport, smooth_table};
use crate::io::open::open_study;
use crate::io::pose_csv::{PoseTable, read_pose_csv, write_pose_csv};
use crate::model::Study;
use crate::track::preprocess::PreprocessOptions;
use crate::track::{TrackError, bone_models};

/// The smoothed copy of `table` (read from `source`, named in errors) for the bones
/// `bones` (default: every bone of the table), with the geometry of `study`'s bone models.
pub fn smooth_poses(
    study: &Study,
    table: &PoseTable,
    source: &Path,
    bones: Option<&[String]>,
    options: &SmoothOptions,
) -> Result<(PoseTable, SmoothReport), TrackError> {
    let geometry = bone_geometry(study, &checked_bones(table, source, bones)?)?;
    smooth_with(table, source, &geometry, options)
}

/// `bones`, or every bone of `table`, each checked to have rows there.
fn checked_bones(
    table: &PoseTable,
    source: &Path,
    bones: Option<&[String]>,
) -> Result<Vec<String>, TrackError> {
    let names = bones.map_or_else(|| table.bones(), <[String]>::to_vec);
    if let Some(missing) = names
        .iter()
        .find(|b| !table.rows.iter().any(|r| &r.bone == *b))
    {
        return Err(TrackError::Setup(format!(
            "{} has no rows of {missing}; its bones are {}",
            source.display(),
            table.bones().join(", ")
        )));
    }
    Ok(names)
}

/// [`smooth_table`] with its errors naming `source`.
fn smooth_with(
    table: &PoseTable,
    source: &Path,
    geometry: &BTreeMap<String, BoneGeometry>,
    options: &SmoothOptions,
) -> Result<(PoseTable, SmoothReport), TrackError> {
    smooth_table(table, geometry, options)
        .map_err(|e| TrackError::Setup(format!("{}: {e}", source.display())))
}

/// The centroid and principal axes of each bone of `names` from `study`'s bone models (the
/// default tracking models, whose axes the tracked standard deviations are about).
pub fn bone_geometry(
    study: &Study,
    names: &[String],
) -> Result<BTreeMap<String, BoneGeometry>, TrackError> {
    let options_for_models = PreprocessOptions::default().bone_model_options();
    let models = bone_models(study, names, &options_for_models)?;
    let mut geometry = BTreeMap::new();
    for (name, model) in &models {
        let axes = model.principal_axes().ok_or_else(|| {
            TrackError::Setup(format!(
                "bone {name} has too few voxels for principal axes, which its standard \
                 deviations are about"
            ))
        })?;
        geometry.insert(
            name.clone(),
            BoneGeometry {
                centroid_ct: model.centroid_ct(),
                axes_ct: DMat3::from_cols(axes.axes[0], axes.axes[1], axes.axes[2]),
            },
        );
    }
    Ok(geometry)
}

/// What [`smooth_file`] read, made and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothRun {
    /// What the smoother did.
    pub report: SmoothReport,
    /// The poses read.
    pub raw: PoseTable,
    /// The poses written.
    pub smoothed: PoseTable,
    /// The bones smoothed and their geometry.
    pub geometry: BTreeMap<String, BoneGeometry>,
}

/// Smooths the pose CSV `poses` of the study at `study` into `out` (see [`smooth_poses`]);
/// `out` must not be `poses`, whose raw trajectory stays.
pub fn smooth_file(
    study: &Path,
    poses: &Path,
    out: &Path,
    bones: Option<&[String]>,
    options: &SmoothOptions,
) -> Result<SmoothRun, TrackError> {
    if same_file(poses, out) {
        return Err(TrackError::Setup(format!(
            "the output {} is the input: give another --out, the raw poses stay",
            out.display()
        )));
    }
    let study = open_study(study)?;
    let raw = read_pose_csv(poses)?;
    let geometry = bone_geometry(&study, &checked_bones(&raw, poses, bones)?)?;
    let (smoothed, report) = smooth_with(&raw, poses, &geometry, options)?;
    write_pose_csv(out, &smoothed)?;
    Ok(SmoothRun {
        report,
        raw,
        smoothed,
        geometry,
    })
}

/// Where `track --smooth` writes without a path: `P.smoothed.csv` beside `P.csv`.
pub fn default_smoothed_path(poses: &Path) -> PathBuf {
    let stem = poses
        .file_stem()
        .map_or_else(|| "poses".into(), |s| s.to_string_lossy().into_owned());
    poses.with_file_name(format!("{stem}.smoothed.csv"))
}

/// Whether `a` and `b` name the same file (the same path, or both existing and the same
/// file once resolved).
fn same_file(a: &Path, b: &Path) -> bool {
    a == b
        || matches!(
            (a.canonicalize(), b.canonicalize()),
            (Ok(x), Ok(y)) if x == y
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_output_sits_beside_the_poses() {
        assert_eq!(
            default_smoothed_path(Path::new("runs/p.csv")),
            Path::new("runs/p.smoothed.csv")
        );
        assert!(same_file(Path::new("a.csv"), Path::new("a.csv")));
        assert!(!same_file(Path::new("a.csv"), Path::new("b.csv")));
    }
}
