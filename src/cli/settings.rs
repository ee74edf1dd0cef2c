//! The registration settings and pre-processing options of `--settings` and `--preprocess`
//! (a JSON file, or the JSON object itself), and the renderer, settings and options an
//! [`EngineArgs`] names.

use std::path::Path;

use anyhow::Context as _;

use super::args::EngineArgs;
use super::bench_args::{DemoFrameArgs, OthersAt};
use crate::drr::{DrrRenderer, create_renderer};
use crate::io::open::open_study;
use crate::track::RegistrationSettings;
use crate::track::preprocess::PreprocessOptions;
use crate::track::run::{settings_for_study, study_settings_problem};
use crate::validation::truth_frame::{DemoFrame, OtherBones};

impl EngineArgs {
    /// The renderer, registration settings (defaults from `study`) and pre-processing
    /// options these name.
    pub fn setup(
        &self,
        study: &Path,
    ) -> anyhow::Result<(
        Box<dyn DrrRenderer>,
        RegistrationSettings,
        PreprocessOptions,
    )> {
        Ok((
            create_renderer(self.backend)?,
            registration_settings(study, self.settings.as_deref())?,
            preprocess_options(self.preprocess.as_deref())?,
        ))
    }
}

impl DemoFrameArgs {
    /// The renderer, registration settings and demo frame these name.
    pub fn setup(&self) -> anyhow::Result<(Box<dyn DrrRenderer>, RegistrationSettings, DemoFrame)> {
        let (renderer, settings, preprocess) = self.engine.setup(&self.study)?;
        let demo = DemoFrame {
            bone: self.bone.clone(),
            frame: self.frame,
            others: match self.others {
                None => OtherBones::Left,
                Some(OthersAt::Truth) => OtherBones::Truth,
                Some(OthersAt::Registered) => OtherBones::Registered,
            },
            preprocess,
        };
        Ok((renderer, settings, demo))
    }
}

/// The defaults for the image width of the study at `study`, with the fields that `file`
/// (JSON) gives replaced.
fn registration_settings(
    study: &Path,
    file: Option<&Path>,
) -> anyhow::Result<RegistrationSettings> {
    let opened = open_study(study)?;
    let Some(f) = file else {
        return Ok(settings_for_study(&opened, None)?);
    };
    let settings = read_json(f, "registration settings", |text| {
        settings_for_study(&opened, Some(text))
    })?;
    if let Some(problem) = study_settings_problem(&opened, &settings) {
        anyhow::bail!("{}: {problem}", f.display());
    }
    Ok(settings)
}

/// The pre-processing options from a JSON file, or the defaults.
pub(super) fn preprocess_options(file: Option<&Path>) -> anyhow::Result<PreprocessOptions> {
    let Some(f) = file else {
        return Ok(PreprocessOptions::default());
    };
    let options: PreprocessOptions = read_json(f, "pre-processing options", |text| {
        serde_json::from_str(text)
    })?;
    if let Some(problem) = options.filters.problem() {
        anyhow::bail!("{}: {problem}", f.display());
    }
    Ok(options)
}

/// `T` parsed by `parse` from `f`: the JSON object itself when the argument is one, else the
/// file it names; errors name the argument and say it is not valid `what`.
pub(super) fn read_json<T>(
    f: &Path,
    what: &str,
    parse: impl FnOnce(&str) -> serde_json::Result<T>,
) -> anyhow::Result<T> {
    // An argument that is a JSON object itself, not a file name.
    if let Some(inline) = f.to_str().filter(|s| s.trim_start().starts_with('{')) {
        return parse(inline).with_context(|| format!("{inline}: not valid {what}"));
    }
    let text =
        std::fs::read_to_string(f).with_context(|| format!("cannot read {}", f.display()))?;
    parse(&text).with_context(|| format!("{}: not valid {what}", f.display()))
}
