//! The manifest of `biplane batch`: a JSON list of tracking trials, each one `biplane track`
//! run whose fields mean what track's options mean (`init` through [`Init::parse`], inline
//! `settings` and `preprocess` through the parsers `--settings` and `--preprocess` use), paths
//! relative to the manifest's folder. Read and checked as a whole before any trial runs:
//! every error names the manifest file and the trial and field (`trials[2].from: ...`).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

use super::RegistrationSettings;
use super::preprocess::PreprocessOptions;
use super::run::Init;
use crate::error::LoadError;
use crate::io::paths::{folder_of, normalised};

/// The fields a trial may have.
pub const TRIAL_FIELDS: [&str; 9] = [
    "study",
    "bones",
    "from",
    "to",
    "init",
    "seed",
    "settings",
    "preprocess",
    "out",
];

/// A manifest read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// Its trials, in the file's order (trial `k` is `trials[k]`).
    pub trials: Vec<BatchTrial>,
}

/// JSON given in a manifest field: the object itself, or a file holding it.
#[derive(Debug, Clone, PartialEq)]
pub enum JsonSource {
    /// The JSON object's text.
    Inline(String),
    /// A JSON file (its path resolved against the manifest's folder).
    File(PathBuf),
}

/// One trial: what `biplane track` would be given, paths resolved against the manifest's
/// folder.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchTrial {
    /// The study file (`track STUDY`).
    pub study: PathBuf,
    /// Bones (`--bones`; empty, the default: every bone of the study).
    pub bones: Vec<String>,
    /// First frame (`--from`; default 0).
    pub from: usize,
    /// Last frame, inclusive (`--to`; default the study's last).
    pub to: Option<usize>,
    /// Start poses (`--init`); `None`, the default, as `track` without `--init`: the demo
    /// truth when it lies beside the study, else the automatic search.
    pub init: Option<Init>,
    /// Seed of a perturbed start (`--seed`; default 1).
    pub seed: u64,
    /// Registration settings over the study's defaults (`--settings`).
    pub settings: Option<JsonSource>,
    /// Pre-processing options (`--preprocess`).
    pub preprocess: Option<JsonSource>,
    /// The pose CSV (`--out`), resumed when it exists.
    pub out: PathBuf,
}

impl Manifest {
    /// Reads and checks the manifest at `path`.
    pub fn read(path: &Path) -> Result<Self, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))?;
        Self::parse(path, &text)
    }

    /// Parses the manifest `text` of the file at `path` (relative paths in it are relative to
    /// that file's folder): `{"trials": [{...}, ...]}`, each trial with a `study` and an
    /// `out` and any other of [`TRIAL_FIELDS`]; no two trials may share an `out`.
    pub fn parse(path: &Path, text: &str) -> Result<Self, LoadError> {
        let bad = |reason: String| LoadError::format(path, reason);
        let root: Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let Value::Object(mut root) = root else {
            return Err(bad(r#"expected an object {"trials": [...]}"#.into()));
        };
        if let Some(key) = root.keys().find(|k| *k != "trials") {
            return Err(bad(format!(
                r#"unknown field "{key}": a manifest holds only "trials""#
            )));
        }
        let list = match root.remove("trials") {
            Some(Value::Array(list)) if !list.is_empty() => list,
            Some(Value::Array(_)) => return Err(bad("trials is empty".into())),
            Some(_) => return Err(bad("trials: expected an array of trials".into())),
            None => return Err(bad(r#"no "trials": expected {"trials": [...]}"#.into())),
        };
        let base = folder_of(path);
        let trials = list
            .into_iter()
            .enumerate()
            .map(|(k, v)| parse_trial(&base, v).map_err(|e| bad(format!("trials[{k}]{e}"))))
            .collect::<Result<Vec<_>, _>>()?;
        for (k, trial) in trials.iter().enumerate() {
            let out = normalised(&trial.out);
            if let Some(j) = trials[..k].iter().position(|t| normalised(&t.out) == out) {
                return Err(bad(format!(
                    "trials[{k}].out: {} is the output of trials[{j}] too",
                    trial.out.display()
                )));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            trials,
        })
    }
}

/// The trial in `value`, its paths resolved against `base`; an error starts with the field
/// (`.from: ...`), or with `: ` when the trial itself is not an object.
fn parse_trial(base: &Path, value: Value) -> Result<BatchTrial, String> {
    let Value::Object(fields) = value else {
        return Err(": expected an object".into());
    };
    if let Some(key) = fields.keys().find(|k| !TRIAL_FIELDS.contains(&k.as_str())) {
        return Err(format!(
            ".{key}: unknown field; a trial has {}",
            TRIAL_FIELDS.join(", ")
        ));
    }
    let required = |key: &str| {
        field::<PathBuf>(&fields, key)?
            .map(|p| base.join(p))
            .ok_or(format!(".{key}: missing (a path relative to the manifest)"))
    };
    let init = field::<String>(&fields, "init")?
        .map(|text| Init::parse(&text))
        .transpose()
        .map_err(|e| format!(".init: {e}"))?;
    let bones = match field::<Vec<String>>(&fields, "bones")? {
        Some(b) if b.is_empty() => {
            return Err(".bones: empty: give at least one bone, or leave it out for all".into());
        }
        b => b.unwrap_or_default(),
    };
    Ok(BatchTrial {
        study: required("study")?,
        bones,
        from: field(&fields, "from")?.unwrap_or(0),
        to: field(&fields, "to")?,
        init: init.map(|i| relative_init(base, i)),
        seed: field(&fields, "seed")?.unwrap_or(1),
        settings: json_source(base, &fields, "settings", |text| {
            RegistrationSettings::from_json_over(text, &RegistrationSettings::default())
                .map(drop)
                .map_err(|e| format!("not valid registration settings: {e}"))
        })?,
        preprocess: json_source(base, &fields, "preprocess", |text| {
            preprocess_from_json(text).map(drop)
        })?,
        out: required("out")?,
    })
}

/// Field `key` of `fields` as a `T` (`None` when absent or null); an error names the field.
fn field<T: DeserializeOwned>(fields: &Map<String, Value>, key: &str) -> Result<Option<T>, String> {
    fields
        .get(key)
        .filter(|v| !v.is_null())
        .map(|v| T::deserialize(v).map_err(|e| format!(".{key}: {e}")))
        .transpose()
}

/// Field `key` as JSON: an object (checked by `check`) or the name of a file holding one
/// (read when the trial runs).
fn json_source(
    base: &Path,
    fields: &Map<String, Value>,
    key: &str,
    check: impl Fn(&str) -> Result<(), String>,
) -> Result<Option<JsonSource>, String> {
    match fields.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(file)) => Ok(Some(JsonSource::File(base.join(file)))),
        Some(object @ Value::Object(_)) => {
            let text = object.to_string();
            check(&text).map_err(|e| format!(".{key}: {e}"))?;
            Ok(Some(JsonSource::Inline(text)))
        }
        Some(_) => Err(format!(
            ".{key}: expected a JSON object or the name of a JSON file"
        )),
    }
}

/// `init` with the pose files it names resolved against `base`.
fn relative_init(base: &Path, init: Init) -> Init {
    match init {
        Init::Csv(p) => Init::Csv(base.join(p)),
        Init::Perturb { deg, mm, around } => Init::Perturb {
            deg,
            mm,
            around: around.map(|p| base.join(p)),
        },
        init @ (Init::Truth | Init::Found(_)) => init,
        Init::Tra(files) => Init::Tra(files.into_iter().map(|p| base.join(p)).collect()),
    }
}

/// Pre-processing options from JSON (fields left out keep their defaults), their filters
/// checked, as `--preprocess` reads them.
pub fn preprocess_from_json(text: &str) -> Result<PreprocessOptions, String> {
    let options: PreprocessOptions =
        serde_json::from_str(text).map_err(|e| format!("not valid pre-processing options: {e}"))?;
    match options.filters.problem() {
        Some(problem) => Err(problem),
        None => Ok(options),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, String> {
        Manifest::parse(Path::new("/lab/batch.json"), text).map_err(|e| e.to_string())
    }

    #[test]
    fn fields_default_as_track_and_paths_are_relative_to_the_manifest() {
        let m = parse(
            r#"{"trials": [
                {"study": "a/study.json", "out": "out/a.csv"},
                {"study": "/data/b.json", "bones": ["ulna"], "from": 3, "to": 9,
                 "init": "perturb:2,1@start.csv", "seed": 5, "out": "b.csv",
                 "settings": {"max_generations": 7}, "preprocess": "pre.json"}
            ]}"#,
        )
        .unwrap();
        let a = &m.trials[0];
        assert_eq!(a.study, Path::new("/lab/a/study.json"));
        assert_eq!(a.out, Path::new("/lab/out/a.csv"));
        assert!(a.bones.is_empty(), "every bone of the study");
        assert_eq!((a.from, a.to, a.seed), (0, None, 1));
        assert_eq!(a.init, None, "as track without --init");
        assert_eq!((&a.settings, &a.preprocess), (&None, &None));
        let b = &m.trials[1];
        assert_eq!(b.study, Path::new("/data/b.json"));
        assert_eq!(b.bones, ["ulna"]);
        assert_eq!((b.from, b.to, b.seed), (3, Some(9), 5));
        assert_eq!(
            b.init,
            Some(Init::Perturb {
                deg: 2.0,
                mm: 1.0,
                around: Some(PathBuf::from("/lab/start.csv"))
            })
        );
        assert_eq!(
            b.settings,
            Some(JsonSource::Inline(r#"{"max_generations":7}"#.into()))
        );
        assert_eq!(
            b.preprocess,
            Some(JsonSource::File(PathBuf::from("/lab/pre.json")))
        );
    }

    #[test]
    fn errors_name_the_file_the_trial_and_the_field() {
        let cases = [
            ("[1]", "expected an object"),
            (r#"{"trial": []}"#, r#"unknown field "trial""#),
            (r#"{"trials": []}"#, "trials is empty"),
            (
                r#"{"trials": [{"study": "s", "out": "o"}, {"study": "s", "from": "a", "out": "p"}]}"#,
                "trials[1].from: invalid type: string",
            ),
            (
                r#"{"trials": [{"study": "s", "out": "o", "bone": ["radius"]}]}"#,
                "trials[0].bone: unknown field",
            ),
            (r#"{"trials": [{"out": "o"}]}"#, "trials[0].study: missing"),
            (
                r#"{"trials": [{"study": "s", "out": "o", "bones": []}]}"#,
                "trials[0].bones: empty",
            ),
            (r#"{"trials": [{"study": "s"}]}"#, "trials[0].out: missing"),
            (
                r#"{"trials": [{"study": "s", "out": "o", "init": "perturb:2"}]}"#,
                "trials[0].init: expected perturb:DEG,MM",
            ),
            (
                r#"{"trials": [{"study": "s", "out": "o", "settings": {"max_generatons": 3}}]}"#,
                "trials[0].settings: not valid registration settings: unknown field",
            ),
            (
                r#"{"trials": [{"study": "s", "out": "o", "preprocess": {"filters": {"smooth_sigma_px": -1}}}]}"#,
                "trials[0].preprocess: filters.smooth_sigma_px must be a finite width >= 0",
            ),
            (
                r#"{"trials": [{"study": "s", "out": "o", "settings": 3}]}"#,
                "trials[0].settings: expected a JSON object or the name of a JSON file",
            ),
            (
                r#"{"trials": [{"study": "s", "out": "x/o.csv"}, {"study": "t", "out": "x/../x/o.csv"}]}"#,
                "trials[1].out: /lab/x/../x/o.csv is the output of trials[0] too",
            ),
            ("{", "not valid JSON"),
        ];
        for (text, expected) in cases {
            let error = parse(text).unwrap_err();
            assert!(error.starts_with("/lab/batch.json: "), "{text}: {error}");
            assert!(error.contains(expected), "{text}: {error}");
        }
    }
}
