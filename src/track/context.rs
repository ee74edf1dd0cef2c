//! What a tracking run reads, made once per run: the bone models of a study (from its CT and
//! labels, with the beads filled in when asked, or from raw bone volumes), the
//! [`TrackContext`] (study, models, renderer, settings, pre-processing, the beads to fill in
//! the frames), and one frame's pre-processed views ([`load_frame`]).

use std::collections::BTreeMap;

use super::TrackError;
use super::preprocess::{PreprocessOptions, Preprocessed, remove_beads};
use super::register::RegistrationSettings;
use crate::drr::{BoneModel, BoneModelOptions, DrrRenderer};
use crate::model::{BoneData, Study};
use crate::rsa::study::bead_diameters_in_views;
use crate::rsa::{CtBeadSettings, find_ct_beads, inpaint_ct};

/// Attenuation per raw unit for bones given as raw volumes (Autoscoper TIFFs, 0-4095): the
/// scale does not matter to gradient correlation, only that it is positive.
const MU_PER_RAW: f32 = 0.02 / 1000.0;

/// The bone models of `names` in `study`.
pub fn bone_models(
    study: &Study,
    names: &[String],
    options: &BoneModelOptions,
) -> Result<BTreeMap<String, BoneModel>, TrackError> {
    // The CT without its beads, when it has any and the options ask for it.
    let clean_ct = match &study.ct {
        Some(ct) if options.inpaint_beads => {
            let beads = find_ct_beads(ct, study.labels.as_ref(), &CtBeadSettings::default());
            (!beads.is_empty()).then(|| {
                let mut clean = ct.clone();
                inpaint_ct(&mut clean, study.labels.as_ref(), &beads);
                clean
            })
        }
        _ => None,
    };
    let ct = clean_ct.as_ref().or(study.ct.as_ref());
    let mut models = BTreeMap::new();
    for name in names {
        let bone = study
            .bone(name)
            .ok_or_else(|| TrackError::Setup(format!("the study has no bone {name:?}")))?;
        let model = match (&bone.data, ct, &study.labels) {
            (BoneData::Label(label), Some(ct), Some(labels)) => {
                BoneModel::from_labels(ct, labels, *label, options)?
            }
            (BoneData::Volume(v), _, _) => BoneModel::from_raw_volume(v, MU_PER_RAW, options)?,
            (BoneData::Label(_), _, _) => {
                return Err(TrackError::Setup(format!(
                    "bone {name:?} is a label but the study has no CT and labels"
                )));
            }
        };
        models.insert(name.clone(), model);
    }
    Ok(models)
}

/// Everything a tracking run reads.
pub struct TrackContext<'a> {
    /// The study (views, frames, frame rate, time offsets).
    pub study: &'a Study,
    /// A model for every bone of the job.
    pub models: &'a BTreeMap<String, BoneModel>,
    /// The DRR backend.
    pub renderer: &'a dyn DrrRenderer,
    /// Registration settings for ordinary frames (first frames and retries widen them).
    pub settings: &'a RegistrationSettings,
    /// X-ray pre-processing.
    pub preprocess: PreprocessOptions,
    /// When beads are to be filled in the frames: their diameter (px) in each view and how
    /// many the CT holds.
    beads: Option<(Vec<f64>, usize)>,
}

impl<'a> TrackContext<'a> {
    /// The context of a run; finds out once whether the study's CT holds beads to remove.
    pub fn new(
        study: &'a Study,
        models: &'a BTreeMap<String, BoneModel>,
        renderer: &'a dyn DrrRenderer,
        settings: &'a RegistrationSettings,
        preprocess: PreprocessOptions,
    ) -> Self {
        let in_ct = match &study.ct {
            Some(ct) if preprocess.inpaint_beads => {
                find_ct_beads(ct, study.labels.as_ref(), &CtBeadSettings::default()).len()
            }
            _ => 0,
        };
        let cams: Vec<_> = study.views.iter().map(|v| &v.camera).collect();
        let beads = (in_ct > 0)
            .then(|| bead_diameters_in_views(&cams, preprocess.bead_mm).ok())
            .flatten()
            .map(|px| (px, in_ct));
        Self {
            study,
            models,
            renderer,
            settings,
            preprocess,
            beads,
        }
    }

    /// Whether beads are filled in the X-ray frames before matching.
    pub fn removes_beads(&self) -> bool {
        self.beads.is_some()
    }
}

/// The pre-processed views of one frame, with their beads filled in when the pre-processing
/// options ask for it.
pub fn load_frame(ctx: &TrackContext<'_>, frame: usize) -> Result<Vec<Preprocessed>, TrackError> {
    let levels = ctx.settings.levels.iter().copied().max().unwrap_or(0) as usize + 1;
    ctx.study
        .views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut f = v.images.frame(frame)?;
            if let Some((px, count)) = &ctx.beads {
                remove_beads(std::sync::Arc::make_mut(&mut f), px[i], *count);
            }
            Ok(Preprocessed::new(&f, levels, &ctx.preprocess))
        })
        .collect()
}
