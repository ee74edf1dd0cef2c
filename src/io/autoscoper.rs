//! Autoscoper trial files (`.cfg`, versions 1.0, 1.1 and 1.2) read as a [`Study`]: one view
//! per `mayaCam_csv` + `CameraRootDir` pair (in file order), one bone per `VolumeFile` with its
//! `VoxelSize` and `VolumeFlip`. From version 1.1 on, relative paths are relative to the
//! `.cfg`; for 1.0 (absolute paths by specification) a relative path is also taken relative to
//! the `.cfg` rather than the working directory. `RenderResolution`, `OptimizationOffsets`,
//! `TrackingFolder` and `FilterFolder` are Autoscoper GUI settings and are accepted but not
//! used. Autoscoper files carry no frame rate: the study gets [`AUTOSCOPER_FRAME_RATE_HZ`].

use std::path::{Path, PathBuf};

use glam::DVec3;

use super::calibration::load_calibration;
use super::frames::{ViewFrames, check_view_count, check_views_pair, open_frames};
use super::tiff_stack::load_tiff_stack;
use super::volume::load_volume;
use crate::error::LoadError;
use crate::model::{Bone, BoneData, Study, View};

/// Frame rate given to studies read from Autoscoper files, which do not record one: 1 Hz, so
/// that times in exported pose files equal frame numbers.
pub const AUTOSCOPER_FRAME_RATE_HZ: f64 = 1.0;

/// The keys of one `.cfg`, in file order.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct AutoscoperCfg {
    /// `Version` as (major, minor); (1, 0) when absent, as Autoscoper assumes.
    pub version: (u32, u32),
    /// `mayaCam_csv` paths, resolved.
    pub cameras: Vec<PathBuf>,
    /// `CameraRootDir` folders, resolved.
    pub image_dirs: Vec<PathBuf>,
    /// `VolumeFile` entries with their voxel size (mm) and flips.
    pub volumes: Vec<CfgVolume>,
}

/// One `VolumeFile` with the `VoxelSize` and `VolumeFlip` that belong to it.
#[derive(Debug, Clone, PartialEq)]
pub struct CfgVolume {
    /// The volume file, resolved.
    pub path: PathBuf,
    /// Voxel size in mm.
    pub voxel_size: DVec3,
    /// Flip of index axes x, y, z.
    pub flip: [bool; 3],
}

/// Parses `.cfg` text; `path` names the file in errors and anchors relative paths.
pub fn parse_autoscoper_cfg(path: &Path, text: &str) -> Result<AutoscoperCfg, LoadError> {
    let base = path.parent().unwrap_or(Path::new("."));
    let resolve = |v: &str| base.join(v.replace('\\', "/"));
    let mut cfg = AutoscoperCfg {
        version: (1, 0),
        ..Default::default()
    };
    let mut volume_files = Vec::new();
    let mut voxel_sizes = Vec::new();
    let mut flips = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |what: String| LoadError::format(path, format!("line {}: {what}", n + 1));
        let (key, value) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        let value = value.trim();
        match key {
            "Version" => {
                let (major, minor) = value.split_once('.').unwrap_or((value, "0"));
                cfg.version = (
                    major
                        .parse()
                        .map_err(|_| bad(format!("bad Version {value:?}")))?,
                    minor
                        .parse()
                        .map_err(|_| bad(format!("bad Version {value:?}")))?,
                );
            }
            "mayaCam_csv" => cfg.cameras.push(resolve(value)),
            "CameraRootDir" => cfg.image_dirs.push(resolve(value)),
            "VolumeFile" => volume_files.push(resolve(value)),
            "VoxelSize" => {
                let v = numbers::<3>(value).map_err(bad)?;
                if v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                    return Err(bad(format!("VoxelSize must be positive, found {value}")));
                }
                voxel_sizes.push(DVec3::from_array(v));
            }
            "VolumeFlip" => {
                let v = numbers::<3>(value).map_err(bad)?;
                flips.push(v.map(|x| x != 0.0));
            }
            "RenderResolution" | "OptimizationOffsets" | "TrackingFolder" | "FilterFolder" => {}
            other => return Err(bad(format!("unknown key {other:?}"))),
        }
    }
    if cfg.cameras.is_empty() {
        return Err(LoadError::format(path, "no mayaCam_csv camera"));
    }
    if cfg.cameras.len() != cfg.image_dirs.len() {
        return Err(LoadError::format(
            path,
            format!(
                "{} cameras (mayaCam_csv) but {} image folders (CameraRootDir)",
                cfg.cameras.len(),
                cfg.image_dirs.len()
            ),
        ));
    }
    let folders: Vec<String> = cfg
        .image_dirs
        .iter()
        .map(|d| d.display().to_string())
        .collect();
    check_view_count(path, &folders)?;
    if volume_files.len() != voxel_sizes.len() {
        return Err(LoadError::format(
            path,
            format!(
                "{} volumes (VolumeFile) but {} voxel sizes (VoxelSize)",
                volume_files.len(),
                voxel_sizes.len()
            ),
        ));
    }
    if flips.len() > volume_files.len() {
        return Err(LoadError::format(
            path,
            "more VolumeFlip lines than volumes",
        ));
    }
    cfg.volumes = volume_files
        .into_iter()
        .zip(voxel_sizes)
        .enumerate()
        .map(|(i, (path, voxel_size))| CfgVolume {
            path,
            voxel_size,
            flip: flips.get(i).copied().unwrap_or([false; 3]),
        })
        .collect();
    Ok(cfg)
}

/// Exactly `N` whitespace-separated numbers.
fn numbers<const N: usize>(value: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> = value
        .split_whitespace()
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| format!("{s:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    v.try_into()
        .map_err(|v: Vec<f64>| format!("expected {N} numbers, found {}", v.len()))
}

/// Loads an Autoscoper `.cfg` trial as a study.
pub fn load_autoscoper_cfg(path: &Path) -> Result<Study, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))?;
    let cfg = parse_autoscoper_cfg(path, &text)?;
    let mut views = Vec::new();
    for (i, (cal, dir)) in cfg.cameras.iter().zip(&cfg.image_dirs).enumerate() {
        let images = open_frames(dir)?;
        let camera = load_calibration(cal, None, Some(images.size()))?;
        let name = dir.file_name().map_or_else(
            || format!("cam{:02}", i + 1),
            |n| n.to_string_lossy().into_owned(),
        );
        views.push(View {
            name,
            camera,
            time_offset_s: 0.0,
            images,
        });
    }
    check_views_pair(path, &ViewFrames::of(&views, &cfg.image_dirs))?;
    let mut bones: Vec<Bone> = Vec::new();
    for v in &cfg.volumes {
        let is_tiff = v
            .path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("tif") || e.eq_ignore_ascii_case("tiff"));
        let volume = if is_tiff {
            load_tiff_stack(&v.path, v.voxel_size, v.flip)?
        } else if v.flip.iter().any(|&f| f) {
            return Err(LoadError::format(
                path,
                format!(
                    "VolumeFlip is only supported for TIFF volumes ({})",
                    v.path.display()
                ),
            ));
        } else {
            load_volume(&v.path, Some(v.voxel_size))?
        };
        let stem = v.path.file_stem().map_or_else(
            || "volume".to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        let mut name = stem.clone();
        let mut k = 2;
        while bones.iter().any(|b| b.name == name) {
            name = format!("{stem}_{k}");
            k += 1;
        }
        bones.push(Bone {
            name,
            data: BoneData::Volume(volume),
        });
    }
    Ok(Study {
        name: path
            .file_stem()
            .map_or_else(|| "trial".into(), |s| s.to_string_lossy().into_owned()),
        frame_rate_hz: AUTOSCOPER_FRAME_RATE_HZ,
        ct: None,
        labels: None,
        bones,
        views,
        source: Some(path.to_path_buf()),
        landmarks: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: &str = "# comment\nVersion 1.2\nmayaCam_csv cal/a.txt\nmayaCam_csv cal\\b.txt\n\
        CameraRootDir cam01/\nCameraRootDir cam02/\nVolumeFile m/rad.tif\nVolumeFlip 0 1 0\n\
        VoxelSize 0.5 0.5 0.625\nVolumeFile m/uln.tif\nVoxelSize 1 1 1\nRenderResolution 512 512\n\
        TrackingFolder Tracking\nOptimizationOffsets 0.1 0.1 0.1 0.1 0.1 0.1\n";

    #[test]
    fn parses_keys_and_resolves_paths() {
        let cfg = parse_autoscoper_cfg(Path::new("/data/trial/t.cfg"), CFG).unwrap();
        assert_eq!(cfg.version, (1, 2));
        assert_eq!(cfg.cameras[1], Path::new("/data/trial/cal/b.txt"));
        assert_eq!(cfg.image_dirs[0], Path::new("/data/trial/cam01/"));
        assert_eq!(cfg.volumes.len(), 2);
        assert_eq!(cfg.volumes[0].flip, [false, true, false]);
        assert_eq!(cfg.volumes[0].voxel_size, DVec3::new(0.5, 0.5, 0.625));
        assert_eq!(cfg.volumes[1].flip, [false; 3]);
    }

    #[test]
    fn one_camera_is_refused() {
        let one = CFG
            .replace("mayaCam_csv cal\\b.txt\n", "")
            .replace("CameraRootDir cam02/\n", "");
        let err = parse_autoscoper_cfg(Path::new("t.cfg"), &one)
            .unwrap_err()
            .to_string();
        assert!(err.contains("t.cfg") && err.contains("one view"), "{err}");
    }

    #[test]
    fn cameras_with_different_frame_counts_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mayacam = "image size\n4,2\n\ncamera matrix\n10,0,1.5\n0,10,0.5\n0,0,1\n\n\
            rotation\n1,0,0\n0,1,0\n0,0,1\n\ntranslation\n0\n0\n100\n";
        std::fs::write(dir.path().join("cam.txt"), mayacam).unwrap();
        crate::io::frames::write_test_frames(&dir.path().join("cam01"), &["a.1.png", "a.2.png"]);
        crate::io::frames::write_test_frames(&dir.path().join("cam02"), &["b.1.png"]);
        let cfg = dir.path().join("trial.cfg");
        let text = "Version 1.1\nmayaCam_csv cam.txt\nmayaCam_csv cam.txt\n\
            CameraRootDir cam01\nCameraRootDir cam02\n";
        std::fs::write(&cfg, text).unwrap();
        let err = load_autoscoper_cfg(&cfg).unwrap_err().to_string();
        assert!(
            err.contains("trial.cfg")
                && err.contains("view cam02")
                && err.contains("has 1 frames")
                && err.contains("view cam01")
                && err.contains("has 2"),
            "{err}"
        );
    }

    #[test]
    fn reports_inconsistent_files() {
        let p = Path::new("t.cfg");
        let missing_dir = CFG.replace("CameraRootDir cam02/\n", "");
        let err = parse_autoscoper_cfg(p, &missing_dir)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("2 cameras") && err.contains("1 image folders"),
            "{err}"
        );
        let bad_size = CFG.replace("VoxelSize 1 1 1", "VoxelSize 1 nan 1");
        let err = parse_autoscoper_cfg(p, &bad_size).unwrap_err().to_string();
        assert!(err.contains("line 11") && err.contains("positive"), "{err}");
        let typo = CFG.replace("VolumeFlip", "VolumeFlop");
        assert!(
            parse_autoscoper_cfg(p, &typo)
                .unwrap_err()
                .to_string()
                .contains("VolumeFlop")
        );
    }
}
