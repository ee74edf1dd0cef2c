//! The validation report of `biplane compare`: the accuracy of pose set A against reference
//! B per bone and anatomical DOF, MAE +- SD and RMSE laid out as Table 1 of the reference
//! study (rows: the three rotations and their total, the three translations and their total;
//! two columns per bone), and optionally the repeatability between two trials by TOST with
//! the margin, both confidence intervals and the p-values. Serialises to JSON as is; renders
//! to Markdown with [`format_markdown`]. Degrees and millimetres.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use super::errors::{ANATOMICAL_ROWS, BoneFrame, Quantity, Row, differences};
use super::stats::{ErrorStats, Tost, TostDesign, tost_paired, tost_welch};
use crate::io::pose_csv::PoseTable;
use crate::kinematics::FrameDefinition;

/// The level of each one-sided test of the repeatability TOST.
pub const TOST_ALPHA: f64 = 0.05;

/// The per-frame anatomical errors of one bone: `(frame, rows)` with rows in the order of
/// [`ANATOMICAL_ROWS`].
pub type FrameErrors = Vec<(usize, [f64; 8])>;

/// Anatomical errors of every bone in `frames` that both tables hold, per frame.
pub fn anatomical_errors(
    a: &PoseTable,
    b: &PoseTable,
    frames: &BTreeMap<String, BoneFrame>,
) -> BTreeMap<String, FrameErrors> {
    frames
        .iter()
        .map(|(bone, f)| {
            let rows = differences(a, b, bone, f.centroid_ct, f.frame.axes)
                .iter()
                .map(|d| (d.frame, d.anatomical()))
                .collect();
            (bone.clone(), rows)
        })
        .filter(|(_, rows): &(String, FrameErrors)| !rows.is_empty())
        .collect()
}

/// One row of a bone's accuracy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowStats {
    /// Row key, e.g. `flexion_extension_deg`.
    pub key: &'static str,
    /// MAE, SD and RMSE of the row (deg or mm).
    #[serde(flatten)]
    pub stats: ErrorStats,
}

/// The accuracy of one bone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneAccuracy {
    /// The bone.
    pub bone: String,
    /// Frames held by both pose sets.
    pub frames: usize,
    /// How its anatomical frame was defined (ISB, with stand-ins, principal axes).
    pub frame_source: FrameDefinition,
    /// The same in words.
    pub frame: String,
    /// The rows in the order of [`ANATOMICAL_ROWS`].
    pub rows: Vec<RowStats>,
}

/// The accuracy of one trial: pose set A against reference B.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Accuracy {
    /// Pose set judged.
    pub a: PathBuf,
    /// Reference pose set.
    pub b: PathBuf,
    /// Per bone, in name order.
    pub bones: Vec<BoneAccuracy>,
}

impl Accuracy {
    /// The accuracy table of the errors `errors` of `a` against `b` in `frames`.
    pub fn new(
        a: PathBuf,
        b: PathBuf,
        errors: &BTreeMap<String, FrameErrors>,
        frames: &BTreeMap<String, BoneFrame>,
    ) -> Self {
        let bones = errors
            .iter()
            .map(|(bone, e)| BoneAccuracy {
                bone: bone.clone(),
                frames: e.len(),
                frame_source: frames[bone].frame.source.clone(),
                frame: frames[bone].describe(),
                rows: ANATOMICAL_ROWS
                    .iter()
                    .enumerate()
                    .map(|(k, row)| RowStats {
                        key: row.key,
                        stats: ErrorStats::of(&column(e, k)),
                    })
                    .collect(),
            })
            .collect();
        Self { a, b, bones }
    }
}

/// Column `k` of a bone's errors.
fn column(errors: &FrameErrors, k: usize) -> Vec<f64> {
    errors.iter().map(|(_, r)| r[k]).collect()
}

/// The repeatability TOST of one row of one bone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowTost {
    /// Row key.
    pub key: &'static str,
    /// MAE of the row in trial 1 (deg or mm).
    pub mae_trial1: f64,
    /// MAE of the row in trial 2.
    pub mae_trial2: f64,
    /// The test of `MAE_1 - MAE_2` on the absolute errors; `None` when it cannot be run
    /// (fewer than two values, no spread).
    pub tost: Option<Tost>,
}

/// The repeatability of one bone between the two trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneRepeatability {
    /// The bone.
    pub bone: String,
    /// Values in trial 1 and trial 2 (for a paired test: the frames both trials hold).
    pub n: [usize; 2],
    /// The rows in the order of [`ANATOMICAL_ROWS`].
    pub rows: Vec<RowTost>,
}

/// The repeatability between trial 1 and trial 2: for every row, whether the mean absolute
/// errors of the two trials are equivalent within the margin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Repeatability {
    /// Equivalence margin of the rotation rows (deg): bounds -margin, +margin.
    pub margin_deg: f64,
    /// Equivalence margin of the translation rows (mm).
    pub margin_mm: f64,
    /// Level of each one-sided test ([`TOST_ALPHA`]); the TOST interval is `1 - 2 alpha`.
    pub alpha: f64,
    /// Paired (frames matched by index) or Welch (independent trials).
    pub design: TostDesign,
    /// Per bone held by both trials.
    pub bones: Vec<BoneRepeatability>,
}

impl Repeatability {
    /// TOST of the absolute errors of every row between trial 1 (`first`) and trial 2
    /// (`second`), with the margins (deg, mm) and the design.
    pub fn new(
        first: &BTreeMap<String, FrameErrors>,
        second: &BTreeMap<String, FrameErrors>,
        margin_deg: f64,
        margin_mm: f64,
        design: TostDesign,
    ) -> Self {
        let bones = first
            .iter()
            .filter_map(|(bone, e1)| {
                let e2 = second.get(bone)?;
                // A paired test compares the same frames; Welch takes all of each trial.
                let (x, y): (FrameErrors, FrameErrors) = match design {
                    TostDesign::Paired => e1
                        .iter()
                        .filter_map(|(f, r1)| {
                            let (_, r2) = e2.iter().find(|(g, _)| g == f)?;
                            Some(((*f, *r1), (*f, *r2)))
                        })
                        .unzip(),
                    TostDesign::Welch => (e1.clone(), e2.clone()),
                };
                let rows = ANATOMICAL_ROWS
                    .iter()
                    .enumerate()
                    .map(|(k, row)| {
                        let abs = |e: &FrameErrors| -> Vec<f64> {
                            column(e, k).iter().map(|v| v.abs()).collect()
                        };
                        let (ax, ay) = (abs(&x), abs(&y));
                        let margin = match row.quantity {
                            Quantity::Rotation => margin_deg,
                            Quantity::Translation => margin_mm,
                        };
                        let tost = match design {
                            TostDesign::Paired => tost_paired(&ax, &ay, margin, TOST_ALPHA),
                            TostDesign::Welch => tost_welch(&ax, &ay, margin, TOST_ALPHA),
                        };
                        RowTost {
                            key: row.key,
                            mae_trial1: super::stats::mean(&ax),
                            mae_trial2: super::stats::mean(&ay),
                            tost,
                        }
                    })
                    .collect();
                Some(BoneRepeatability {
                    bone: bone.clone(),
                    n: [x.len(), y.len()],
                    rows,
                })
            })
            .collect();
        Self {
            margin_deg,
            margin_mm,
            alpha: TOST_ALPHA,
            design,
            bones,
        }
    }
}

/// The whole report of `biplane compare`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareReport {
    /// The study the bone frames and centroids come from.
    pub study: PathBuf,
    /// Where the landmarks of the anatomical frames came from, in words.
    pub landmarks: String,
    /// Trial 1: A against B.
    pub accuracy: Accuracy,
    /// Trial 2: A2 against B2, when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trial2: Option<Accuracy>,
    /// Trial 1 against trial 2, when trial 2 is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub repeatability: Option<Repeatability>,
}

/// A row's label with its unit, e.g. `Flexion-extension (deg)`.
fn label(row: &Row) -> String {
    format!("{} ({})", row.label, row.quantity.unit())
}

/// The accuracy of one trial as a Markdown table in the layout of Table 1 of the reference
/// study: one row per DOF (rotations, then translations, each with its total), two columns
/// per bone (MAE +- SD, RMSE), and the frame count and frame definition under the table.
fn accuracy_table(out: &mut String, acc: &Accuracy) {
    let _ = writeln!(
        out,
        "`{}` against the reference `{}`.\n",
        acc.a.display(),
        acc.b.display()
    );
    let mut header = String::from("| |");
    let mut rule = String::from("| --- |");
    for b in &acc.bones {
        let _ = write!(header, " {} MAE ± SD | {} RMSE |", b.bone, b.bone);
        rule.push_str(" ---: | ---: |");
    }
    let _ = writeln!(out, "{header}\n{rule}");
    for (k, row) in ANATOMICAL_ROWS.iter().enumerate() {
        let bold = row.key.starts_with("total");
        let name = label(row);
        let mut line = if bold {
            format!("| **{name}** |")
        } else {
            format!("| {name} |")
        };
        for b in &acc.bones {
            let s = b.rows[k].stats;
            let _ = write!(line, " {:.3} ± {:.3} | {:.3} |", s.mae, s.sd, s.rmse);
        }
        let _ = writeln!(out, "{line}");
    }
    let mut frames = String::from("| Frames |");
    for b in &acc.bones {
        let _ = write!(frames, " {} | |", b.frames);
    }
    let _ = writeln!(out, "{frames}\n");
    for b in &acc.bones {
        let _ = writeln!(out, "- {}: {} frame", b.bone, b.frame);
    }
    out.push('\n');
}

/// `[lo, hi]` with three decimals.
fn interval(ci: [f64; 2]) -> String {
    format!("[{:.3}, {:.3}]", ci[0], ci[1])
}

/// A p-value with three significant digits, `< 0.001` below that.
fn p_value(p: f64) -> String {
    if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("{p:.3}")
    }
}

/// The report as Markdown: the accuracy table of each trial, then the repeatability TOST
/// with its margin, intervals and p-values.
pub fn format_markdown(report: &CompareReport) -> String {
    let mut out = String::from("# Validation report\n\n");
    let _ = writeln!(
        out,
        "Study `{}`; landmarks: {}. Errors are the pose of A relative to the reference B in \
         each bone's anatomical frame (+X anterior, +Y proximal, +Z to the subject's right): \
         rotations as ISB Cardan angles (flexion about Z, varus about X, rotation about Y), \
         translations of the bone's centroid; totals are the rotation angle of R_a^T R_b and \
         the centroid distance. MAE ± SD of the absolute errors, and RMSE.\n",
        report.study.display(),
        report.landmarks
    );
    out.push_str("## Accuracy, trial 1\n\n");
    accuracy_table(&mut out, &report.accuracy);
    if let Some(t2) = &report.trial2 {
        out.push_str("## Accuracy, trial 2\n\n");
        accuracy_table(&mut out, t2);
    }
    if let Some(r) = &report.repeatability {
        repeatability_table(&mut out, r);
    }
    out
}

/// The repeatability section: the test, its margin, and one row per bone and DOF.
fn repeatability_table(out: &mut String, r: &Repeatability) {
    let design = match r.design {
        TostDesign::Paired => "paired by frame",
        TostDesign::Welch => "unpaired, Welch",
    };
    let _ = writeln!(
        out,
        "## Repeatability between trials (TOST)\n\n\
         Two one-sided t-tests ({design}) of the difference of the mean absolute errors, \
         trial 1 minus trial 2, against the equivalence margin ±{:.3} deg (rotations) and \
         ±{:.3} mm (translations), each one-sided test at alpha = {}. Equivalent when both \
         are rejected, i.e. when the {:.0}% confidence interval lies inside the margin; the \
         95% interval is given too.\n",
        r.margin_deg,
        r.margin_mm,
        r.alpha,
        100.0 * (1.0 - 2.0 * r.alpha)
    );
    let _ = writeln!(
        out,
        "| Bone | DOF | MAE 1 | MAE 2 | Difference | 95% CI | {:.0}% CI | p lower | p upper | \
         p TOST | Equivalent |\n| --- | --- | ---: | ---: | ---: | --- | --- | ---: | ---: | \
         ---: | --- |",
        100.0 * (1.0 - 2.0 * r.alpha)
    );
    for b in &r.bones {
        for (row, t) in ANATOMICAL_ROWS.iter().zip(&b.rows) {
            let _ = write!(
                out,
                "| {} | {} | {:.3} | {:.3} |",
                b.bone,
                label(row),
                t.mae_trial1,
                t.mae_trial2
            );
            let _ = match &t.tost {
                Some(s) => writeln!(
                    out,
                    " {:.3} | {} | {} | {} | {} | {} | {} |",
                    s.difference,
                    interval(s.ci95),
                    interval(s.ci_tost),
                    p_value(s.p_lower),
                    p_value(s.p_upper),
                    p_value(s.p),
                    if s.equivalent { "yes" } else { "no" }
                ),
                None => writeln!(out, " | | | | | | not testable |"),
            };
        }
    }
    out.push('\n');
    for b in &r.bones {
        let _ = writeln!(
            out,
            "- {}: {} values in trial 1, {} in trial 2",
            b.bone, b.n[0], b.n[1]
        );
    }
}
