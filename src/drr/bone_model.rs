//! [`BoneModel`]: one bone as the renderers see it, a cropped f32 attenuation sub-volume
//! (per mm) on the CT's own grid (same axes, possibly oblique to the CT frame), with its
//! bounding box and centroid in CT mm.
//!
//! Built from a CT in HU plus bone labels (`mu = 0.02/mm * max(0, 1 + HU/1000)`, DESIGN.md §3),
//! from a per-bone volume of raw values (an Autoscoper bone model; the caller gives the factor
//! from raw value to attenuation per mm), or from a ready attenuation volume.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use glam::{DMat3, DMat4, DVec3};

use super::DrrError;
use super::occupancy::Occupancy;
use crate::model::fit::{PrincipalAxes, principal_axes};
use crate::model::{BoneLabels, Camera, Pose, Volume};

/// Attenuation of water per mm, the scale of the HU -> attenuation conversion.
pub const MU_WATER_PER_MM: f32 = 0.02;

/// Attenuation per mm of a CT value in Hounsfield units: `0.02 * max(0, 1 + HU / 1000)`.
pub fn hu_to_mu(hu: f32) -> f32 {
    MU_WATER_PER_MM * (1.0 + hu / 1000.0).max(0.0)
}

/// How to cut a bone out of its volume.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct BoneModelOptions {
    /// Margin (mm) added around the labelled voxels' bounding box on every side; at least one
    /// voxel is always added so the trilinear profile falls to zero inside the box.
    pub margin_mm: f64,
    /// Keep the CT's (unlabelled) tissue inside the margin instead of setting it to zero.
    pub keep_soft_tissue: bool,
    /// Factor on the attenuation of the bone's own voxels (1 = physical), e.g. to make the
    /// bone stand out against the soft tissue of the X-ray.
    pub bone_boost: f32,
    /// Replace metal beads found in the CT by the surrounding tissue before cutting out the
    /// bone (done by `track::bone_models`, which knows how to find them).
    pub inpaint_beads: bool,
    /// The tissue the bone displaces (see [`DisplacedTissue`]).
    pub displaced: DisplacedTissue,
}

/// What a bone model subtracts from its voxels: in a radiograph the bone takes the place of
/// soft tissue, so the contrast it adds is its attenuation in excess of that tissue. With a
/// tissue value, each bone voxel carries only that excess, and so do the unlabelled voxels
/// touching the bone and no other bone (its partial-volume rim, which majority labels leave
/// out), where the excess is positive. Ignored with `keep_soft_tissue` (the kept tissue is
/// the displaced one).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisplacedTissue {
    /// Nothing: the bone's own attenuation (its rim left out).
    None,
    /// The median CT value of the soft tissue around the bone: the unlabelled voxels of its
    /// box and margin that touch no labelled voxel, above -500 HU (not air); nothing is
    /// subtracted (and no rim taken in) when there are none.
    Auto,
    /// This CT value (HU).
    Hu(f32),
}

impl Default for BoneModelOptions {
    fn default() -> Self {
        Self {
            margin_mm: 2.0,
            keep_soft_tissue: false,
            bone_boost: 1.0,
            inpaint_beads: true,
            displaced: DisplacedTissue::None,
        }
    }
}

impl BoneModelOptions {
    fn check(&self) -> Result<(), DrrError> {
        if !(self.margin_mm.is_finite() && self.margin_mm >= 0.0) {
            return Err(DrrError::BadOption(format!(
                "margin {} mm must be finite and >= 0",
                self.margin_mm
            )));
        }
        if !(self.bone_boost.is_finite() && self.bone_boost > 0.0) {
            return Err(DrrError::BadOption(format!(
                "bone boost {} must be finite and > 0",
                self.bone_boost
            )));
        }
        Ok(())
    }
}

/// Checks that `v` holds one value per voxel (its fields are public, so this is not a given).
fn check_len(v: &Volume) -> Result<(), DrrError> {
    let n = v.dims.iter().product::<usize>();
    if v.data.len() != n {
        return Err(DrrError::BadOption(format!(
            "volume of {:?} voxels holds {} values",
            v.dims,
            v.data.len()
        )));
    }
    Ok(())
}

/// The index box `lo..=hi` grown by `margin_mm` (at least one voxel) and clipped to `v`, as
/// start and end (exclusive) indices.
fn grown_box(
    v: &Volume,
    lo: [usize; 3],
    hi: [usize; 3],
    margin_mm: f64,
) -> ([usize; 3], [usize; 3]) {
    let grow = margin_voxels(v, margin_mm);
    (
        std::array::from_fn(|a| lo[a].saturating_sub(grow[a])),
        std::array::from_fn(|a| (hi[a] + grow[a] + 1).min(v.dims[a])),
    )
}

/// The fewest voxels a crop's margin has per axis (more than `margin_mm` may ask for): the
/// bone's partial-volume rim ([`DisplacedTissue`]) and four zero planes beyond it, so that
/// every voxel within two of a face is zero, also in the copies binned along the rays
/// ([`BoneModel::along_rays`]): the faces are clear, and the CPU renderer takes its plane
/// march (`march.rs`) rather than the brick walk (tracking the demo ~1.9x faster).
const MIN_MARGIN_VOXELS: usize = 5;

/// A margin of `margin_mm` in voxels of `v` along each axis, at least one (so the trilinear
/// profile reaches zero inside a crop and every axis has the two voxels interpolation needs).
fn margin_voxels(v: &Volume, margin_mm: f64) -> [usize; 3] {
    std::array::from_fn(|a| ((margin_mm / v.spacing[a]).ceil() as usize).max(1))
}

/// The median of `values` (reordered), `None` when empty.
fn median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// Source of unique model ids, so a GPU renderer can keep a model's upload while it lives.
static NEXT_MODEL_ID: AtomicU64 = AtomicU64::new(1);

/// A bone ready to render: attenuation per mm on a sub-grid of its CT, with the sub-grid's
/// index -> CT affine (the CT's axes, shifted to the crop corner).
#[derive(Debug, Clone, PartialEq)]
pub struct BoneModel {
    volume: Volume,
    index_from_ct: DMat4,
    centroid_ct: DVec3,
    axes: Option<PrincipalAxes>,
    occupancy: Occupancy,
    id: u64,
    binned: BinnedCopies,
}

/// The model's copies binned along each index axis ([`BoneModel::binned_along`]), made on
/// first use and shared by the model's clones. Derived from the voxels, so not part of the
/// model's value: any two compare equal.
#[derive(Clone, Default)]
struct BinnedCopies(Arc<[OnceLock<BoneModel>; 3]>);

impl PartialEq for BinnedCopies {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for BinnedCopies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let made: Vec<bool> = self.0.iter().map(|c| c.get().is_some()).collect();
        f.debug_tuple("BinnedCopies").field(&made).finish()
    }
}

impl BoneModel {
    /// The voxels of `ct` (HU) that carry `label` in `labels`, cropped to their bounding box
    /// plus the margin and converted to attenuation per mm.
    pub fn from_labels(
        ct: &Volume,
        labels: &BoneLabels,
        label: u16,
        options: &BoneModelOptions,
    ) -> Result<Self, DrrError> {
        options.check()?;
        check_len(ct)?;
        if !labels.matches_grid(ct) || labels.data.len() != ct.data.len() {
            return Err(DrrError::GridMismatch);
        }
        let ((lo, hi), _) = labels
            .index_box(label)
            .ok_or(DrrError::LabelNotFound { label })?;
        let [nx, ny, nz] = ct.dims;
        // Whether voxel `n`'s 26-neighbourhood (itself included) holds a voxel of the bone,
        // and one of another bone.
        let neighbours = |n: usize| {
            let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
            let near = |c: usize, d: usize| c.saturating_sub(1)..=(c + 1).min(d - 1);
            let (mut own, mut other) = (false, false);
            for kk in near(k, nz) {
                for jj in near(j, ny) {
                    for ii in near(i, nx) {
                        match labels.data[ii + nx * (jj + ny * kk)] {
                            0 => {}
                            l if l == label => own = true,
                            _ => other = true,
                        }
                    }
                }
            }
            (own, other)
        };
        // An unlabelled voxel touching the bone and no other bone (a voxel between two bones
        // holds some of each).
        let rim = |n: usize| labels.data[n] == 0 && neighbours(n) == (true, false);
        // Kept soft tissue is the tissue the bone displaced: nothing to subtract then.
        let displaced = if options.keep_soft_tissue {
            DisplacedTissue::None
        } else {
            options.displaced
        };
        let tissue_hu = match displaced {
            DisplacedTissue::None => None,
            DisplacedTissue::Hu(hu) => Some(hu),
            DisplacedTissue::Auto => {
                let (start, end) = grown_box(ct, lo, hi, options.margin_mm);
                let mut around = Vec::new();
                for k in start[2]..end[2] {
                    for j in start[1]..end[1] {
                        for i in start[0]..end[0] {
                            let n = i + nx * (j + ny * k);
                            let clear = labels.data[n] == 0 && neighbours(n) == (false, false);
                            if clear && ct.data[n] > -500.0 {
                                around.push(ct.data[n]);
                            }
                        }
                    }
                }
                median(&mut around)
            }
        };
        let base = tissue_hu.map_or(0.0, hu_to_mu);
        Self::crop(ct, lo, hi, options, |n| {
            let mu = hu_to_mu(ct.data[n]);
            if labels.data[n] == label {
                ((mu - base).max(0.0) * options.bone_boost, true)
            } else if options.keep_soft_tissue {
                (mu, false)
            } else if tissue_hu.is_some() && rim(n) {
                ((mu - base).max(0.0) * options.bone_boost, false)
            } else {
                (0.0, false)
            }
        })
    }

    /// A bone given as its own volume of raw values (e.g. an Autoscoper bone model, zero
    /// outside the bone): attenuation per mm = `max(0, raw * mu_per_raw) * bone_boost`. The
    /// bone is the voxels of positive attenuation, cropped to their box plus the margin.
    pub fn from_raw_volume(
        volume: &Volume,
        mu_per_raw: f32,
        options: &BoneModelOptions,
    ) -> Result<Self, DrrError> {
        options.check()?;
        check_len(volume)?;
        if !(mu_per_raw.is_finite() && mu_per_raw > 0.0) {
            return Err(DrrError::BadOption(format!(
                "raw-to-attenuation factor {mu_per_raw} must be finite and > 0"
            )));
        }
        let mu = |n: usize| (volume.data[n] * mu_per_raw).max(0.0) * options.bone_boost;
        let [nx, ny, _] = volume.dims;
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        for n in (0..volume.data.len()).filter(|&n| mu(n) > 0.0) {
            let ijk = [n % nx, (n / nx) % ny, n / (nx * ny)];
            for a in 0..3 {
                lo[a] = lo[a].min(ijk[a]);
                hi[a] = hi[a].max(ijk[a]);
            }
        }
        if lo[0] == usize::MAX {
            return Err(DrrError::EmptyVolume);
        }
        Self::crop(volume, lo, hi, options, |n| {
            let v = mu(n);
            (v, v > 0.0)
        })
    }

    /// A model from a volume that already holds attenuation per mm, used as is (no crop).
    /// The centroid is that of the voxels of positive attenuation.
    pub fn from_attenuation(volume: Volume) -> Result<Self, DrrError> {
        check_len(&volume)?;
        if volume.dims.iter().any(|&d| d < 2) {
            return Err(DrrError::BadOption(format!(
                "attenuation volume of {:?} voxels needs at least 2 along each axis",
                volume.dims
            )));
        }
        if volume.data.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(DrrError::BadOption(
                "attenuation must be finite and >= 0 in every voxel".into(),
            ));
        }
        let [nx, ny, _] = volume.dims;
        let mut sum = DVec3::ZERO;
        let mut count = 0usize;
        for (n, _) in volume.data.iter().enumerate().filter(|&(_, &v)| v > 0.0) {
            sum += DVec3::new(
                (n % nx) as f64,
                ((n / nx) % ny) as f64,
                (n / (nx * ny)) as f64,
            );
            count += 1;
        }
        if count == 0 {
            return Err(DrrError::EmptyVolume);
        }
        Self::finish(volume, sum / count as f64)
    }

    /// Copies the index box `lo..=hi` of `source`, grown by the margin (voxels beyond the
    /// source read as zero), taking each voxel from `voxel(n) = (attenuation, is_bone)` (`n` =
    /// linear index in `source`). The centroid is that of the bone voxels.
    fn crop(
        source: &Volume,
        lo: [usize; 3],
        hi: [usize; 3],
        options: &BoneModelOptions,
        voxel: impl Fn(usize) -> (f32, bool),
    ) -> Result<Self, DrrError> {
        let margin =
            margin_voxels(source, options.margin_mm).map(|m| m.max(MIN_MARGIN_VOXELS) as i64);
        let start: [i64; 3] = std::array::from_fn(|a| lo[a] as i64 - margin[a]);
        let dims: [usize; 3] =
            std::array::from_fn(|a| (hi[a] - lo[a]) + 1 + 2 * margin[a] as usize);
        let n_voxels = crate::model::volume::checked_voxel_count(dims)
            .map_err(|e| DrrError::BadOption(format!("crop with this margin: {e}")))?;
        let mut data = vec![0.0f32; n_voxels];
        let mut sum = DVec3::ZERO;
        let mut count = 0usize;
        let [sx, sy, sz] = source.dims.map(|d| d as i64);
        for k in 0..dims[2] {
            let ck = start[2] + k as i64;
            for j in 0..dims[1] {
                let cj = start[1] + j as i64;
                if !(0..sz).contains(&ck) || !(0..sy).contains(&cj) {
                    continue;
                }
                for i in 0..dims[0] {
                    let ci = start[0] + i as i64;
                    if !(0..sx).contains(&ci) {
                        continue;
                    }
                    let (v, is_bone) = voxel((ci + sx * (cj + sy * ck)) as usize);
                    data[i + dims[0] * (j + dims[1] * k)] = v;
                    if is_bone {
                        sum += DVec3::new(i as f64, j as f64, k as f64);
                        count += 1;
                    }
                }
            }
        }
        let shift = DMat4::from_translation(DVec3::new(
            start[0] as f64,
            start[1] as f64,
            start[2] as f64,
        ));
        let volume = Volume::from_affine(dims, source.index_to_ct * shift, data)
            .map_err(|e| DrrError::BadOption(e.to_string()))?;
        Self::finish(volume, sum / count.max(1) as f64)
    }

    /// Completes a model from its volume and the centroid in its own index coordinates.
    fn finish(volume: Volume, centroid_index: DVec3) -> Result<Self, DrrError> {
        let det = volume.index_to_ct.determinant();
        if !volume.index_to_ct.is_finite() || det.abs() < 1e-12 {
            return Err(DrrError::BadOption(format!(
                "the volume's index -> CT affine is singular or not finite (det {det:e})"
            )));
        }
        let [nx, ny, _] = volume.dims;
        let points: Vec<DVec3> = volume
            .data
            .iter()
            .enumerate()
            .filter(|&(_, &mu)| mu > 0.0)
            .map(|(n, _)| {
                volume.ct_point(DVec3::new(
                    (n % nx) as f64,
                    ((n / nx) % ny) as f64,
                    (n / (nx * ny)) as f64,
                ))
            })
            .collect();
        let centroid_ct = volume.ct_point(centroid_index);
        let axes = principal_axes(&points).ok();
        Ok(Self::assemble(volume, centroid_ct, axes))
    }

    /// A model of `volume` (affine checked invertible) with the given centroid and axes; the
    /// rest (inverse affine, occupancy, id) derived here.
    fn assemble(volume: Volume, centroid_ct: DVec3, axes: Option<PrincipalAxes>) -> Self {
        Self {
            index_from_ct: volume.index_to_ct.inverse(),
            centroid_ct,
            axes,
            occupancy: Occupancy::new(volume.dims, &volume.data),
            id: NEXT_MODEL_ID.fetch_add(1, Ordering::Relaxed),
            binned: BinnedCopies::default(),
            volume,
        }
    }

    /// This model with each pair of its voxel planes normal to index axis `axis` (0, 1 or 2;
    /// panics otherwise) averaged into one plane of twice the spacing, made on first use and
    /// kept. A ray along that axis, sampled once per voxel plane ([`super::SamplePlan`]),
    /// gets the same line integral from half the samples: each sample of the pair's mean
    /// stands for the two planes' samples at twice their weight. A ray oblique to the axis
    /// sees the two planes' voxels at one in-plane position instead of two, a blur across the
    /// ray by the in-plane offset between the planes (`tan` of the ray's angle to the axis,
    /// in voxels). The copy keeps this model's centroid and principal axes, which the pose
    /// parameters and the long-axis polish pivot on.
    pub fn binned_along(&self, axis: usize) -> &BoneModel {
        self.binned.0[axis].get_or_init(|| self.bin(axis))
    }

    /// The model to render this bone from at `pose` in the view of `camera`: its copy binned
    /// along the voxel axis the rays run along ([`Self::binned_along`]: half the samples per
    /// ray) when the ray through the centroid advances along that axis at least twice as fast
    /// (in voxels) as along either other one, so that the binned axis stays the renderer's
    /// sampling axis over the bone and the planes of a merged pair lie at most half a voxel
    /// apart across the ray; else this model.
    pub fn along_rays(&self, camera: &Camera, pose: &Pose) -> &BoneModel {
        let towards = pose.apply(self.centroid_ct) - camera.center();
        let step =
            (DMat3::from_mat4(self.index_from_ct) * pose.rotation.transpose() * towards).abs();
        let axis = step.max_position();
        let across = (0..3)
            .filter(|&a| a != axis)
            .map(|a| step[a])
            .fold(0.0, f64::max);
        if step[axis] >= 2.0 * across {
            self.binned_along(axis)
        } else {
            self
        }
    }

    /// The copy [`Self::binned_along`] keeps: plane `p` of the copy is the mean of planes
    /// `2p - 1` and `2p` (zero beyond the faces), centred at index `2p - 0.5` of this grid.
    fn bin(&self, axis: usize) -> BoneModel {
        let v = &self.volume;
        let mut dims = v.dims;
        dims[axis] = v.dims[axis] / 2 + 1;
        let strides = [1, v.dims[0], v.dims[0] * v.dims[1]];
        let mut data = vec![0.0f32; dims.iter().product()];
        for k in 0..v.dims[2] {
            for j in 0..v.dims[1] {
                for i in 0..v.dims[0] {
                    let mut c = [i, j, k];
                    c[axis] = c[axis].div_ceil(2);
                    let n = i * strides[0] + j * strides[1] + k * strides[2];
                    data[c[0] + dims[0] * (c[1] + dims[1] * c[2])] += 0.5 * v.data[n];
                }
            }
        }
        let mut shift = DVec3::ZERO;
        shift[axis] = -0.5;
        let mut scale = DVec3::ONE;
        scale[axis] = 2.0;
        let affine = v.index_to_ct * DMat4::from_translation(shift) * DMat4::from_scale(scale);
        let volume = Volume {
            dims,
            spacing: {
                let mut spacing = v.spacing;
                spacing[axis] *= 2.0;
                spacing
            },
            index_to_ct: affine,
            data,
        };
        Self::assemble(volume, self.centroid_ct, self.axes)
    }

    /// The attenuation sub-volume (per mm) with its index -> CT affine.
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// CT mm -> voxel index of the sub-volume (the inverse of its affine).
    pub fn index_from_ct(&self) -> DMat4 {
        self.index_from_ct
    }

    /// Centroid (CT mm) of the bone's voxels (the labelled voxels, or the positive ones).
    pub fn centroid_ct(&self) -> DVec3 {
        self.centroid_ct
    }

    /// Principal axes (CT frame) of the voxels of positive attenuation, by decreasing
    /// extent; `None` when there are too few such voxels.
    pub fn principal_axes(&self) -> Option<&PrincipalAxes> {
        self.axes.as_ref()
    }

    /// Axis-aligned CT-frame box `[min, max]` (mm) of the sub-volume's voxel extent.
    pub fn bbox_ct(&self) -> [DVec3; 2] {
        self.volume.bbox_ct()
    }

    /// The 8 corners (CT mm) of the sub-volume's voxel extent (index `-0.5` and `dims - 0.5`
    /// on each axis); tighter than [`BoneModel::bbox_ct`] when the grid is oblique.
    pub fn corners_ct(&self) -> [DVec3; 8] {
        let d = self.volume.dims;
        std::array::from_fn(|c| {
            let pick = |a: usize| {
                if c >> a & 1 == 0 {
                    -0.5
                } else {
                    d[a] as f64 - 0.5
                }
            };
            self.volume.ct_point(DVec3::new(pick(0), pick(1), pick(2)))
        })
    }

    /// Where its trilinear samples can be non-zero (voxel bricks), for empty-space skipping.
    pub(crate) fn occupancy(&self) -> &Occupancy {
        &self.occupancy
    }

    /// A number unique to this model in the process (a clone shares it: same voxels).
    pub fn id(&self) -> u64 {
        self.id
    }
}
