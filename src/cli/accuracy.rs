//! `biplane bench accuracy`: tracking accuracy over the demo's variants
//! ([`crate::validation::accuracy`]), a progress line per variant on stderr and the table (or
//! JSON) on stdout.

use super::demo::parse_factor;
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;

use anyhow::Context as _;

use super::bench_args::BenchAccuracy;
use super::print_report;
use super::progress::ProgressBar;
use super::settings::{preprocess_options, read_json};
use super::track::parse_bones;
use crate::drr::create_renderer;
use crate::phantom::{DemoSize, Trial};
use crate::validation::accuracy::{
    AccuracyConfig, AccuracyProgress, AccuracyReport, AccuracyRow, run_accuracy,
};
use crate::validation::uncertainty::UncertaintyCheck;

/// `A..B` (inclusive, `A <= B`) as `(A, B)`, or a single `N` as `(N, N)`.
fn parse_range(text: &str) -> Result<(usize, usize), String> {
    let number = |s: &str| {
        s.trim()
            .parse::<usize>()
            .map_err(|_| format!("{s:?} is not a whole number"))
    };
    let (a, b) = match text.split_once("..") {
        Some((a, b)) => (number(a)?, number(b)?),
        None => {
            let n = number(text)?;
            (n, n)
        }
    };
    if a > b {
        return Err(format!("{text:?} runs backwards: write {b}..{a}"));
    }
    Ok((a, b))
}

/// Variant numbers from `1..10` (inclusive), `1,3,5` or a mix (`0,4..6`), each once.
pub fn parse_variants(text: &str) -> Result<Vec<u32>, String> {
    let mut variants = Vec::new();
    for item in text.split(',') {
        if item.trim().is_empty() {
            return Err(format!(
                "{text:?} has an empty item: expected numbers or ranges A..B, comma-separated"
            ));
        }
        let (a, b) = parse_range(item)?;
        for v in a..=b {
            let v = u32::try_from(v).map_err(|_| format!("variant {v} is too large"))?;
            if variants.contains(&v) {
                return Err(format!("variant {v} is given twice in {text:?}"));
            }
            variants.push(v);
        }
    }
    Ok(variants)
}

/// The trials `--trial` names: one by name, or `all`.
pub(crate) fn parse_trials(text: &str) -> anyhow::Result<Vec<Trial>> {
    if text == "all" {
        return Ok(Trial::ALL.to_vec());
    }
    Trial::from_name(text).map(|t| vec![t]).with_context(|| {
        format!("--trial {text:?}: expected phantom-rotation, plri-dislocation or all")
    })
}

/// The coverage columns of a row: within 1 and 2 SD, the long axis's rank correlation and the
/// 68th percentile of `|error| / sd` (dashes without deviations).
fn uncertainty_cells(check: Option<&UncertaintyCheck>) -> String {
    match check {
        Some(u) => format!(
            "{:>5.2} {:>5.2} {:>5} {:>5.2}",
            u.coverage_1sd,
            u.coverage_2sd,
            u.spearman.map_or_else(|| "-".into(), |r| format!("{r:.2}")),
            u.z_68
        ),
        None => format!("{:>5} {:>5} {:>5} {:>5}", "-", "-", "-", "-"),
    }
}

/// The rows and the summary as text tables.
pub fn format_accuracy(report: &AccuracyReport) -> String {
    let mut out = format!(
        "{:<17} {:>7} {:<7} {:>6} {:>8} {:>7} {:>16} {:>16} {:>7} {:>6} {:>8} {:>5} {:>5} {:>5} {:>5}\n",
        "trial",
        "variant",
        "bone",
        "frames",
        "rot deg",
        "tr mm",
        "worst deg (fr)",
        "worst mm (fr)",
        "suspect",
        "failed",
        "s/b-fr",
        "in1sd",
        "in2sd",
        "rho",
        "z68"
    );
    for r in &report.rows {
        let e = &r.errors;
        let _ = writeln!(
            out,
            "{:<17} {:>7} {:<7} {:>6} {:>8.3} {:>7.3} {:>16} {:>16} {:>7} {:>6} {:>8.2} {}{}",
            r.trial,
            r.variant,
            r.bone,
            r.frames,
            e.rotation_mae_deg,
            e.translation_mae_mm,
            format!("{:.3} ({})", e.worst_rotation.error, e.worst_rotation.frame),
            format!(
                "{:.3} ({})",
                e.worst_translation.error, e.worst_translation.frame
            ),
            r.suspect,
            r.failed,
            r.seconds_per_bone_frame,
            uncertainty_cells(r.uncertainty.as_ref()),
            r.smoothed.map_or_else(String::new, |s| format!(
                "  smoothed {:.3} deg {:.3} mm, worst {:.3} ({}){}",
                s.rotation_mae_deg,
                s.translation_mae_mm,
                s.worst_rotation.error,
                s.worst_rotation.frame,
                r.smoothed_uncertainty
                    .as_ref()
                    .map_or_else(String::new, |u| format!(
                        ", in1sd {:.2} in2sd {:.2}",
                        u.coverage_1sd, u.coverage_2sd
                    ))
            ))
        );
    }
    let _ = writeln!(
        out,
        "\nover the variants: median (the upper of an even count) and worst (variant) of the MAEs\n\
         {:<17} {:<7} {:>8} {:>10} {:>14} {:>9} {:>14} {:>7} {:>6}",
        "trial",
        "bone",
        "variants",
        "rot median",
        "rot worst (v)",
        "tr median",
        "tr worst (v)",
        "suspect",
        "failed"
    );
    for s in &report.summary {
        let (r, t) = (&s.rotation_mae_deg, &s.translation_mae_mm);
        let _ = writeln!(
            out,
            "{:<17} {:<7} {:>8} {:>10.3} {:>14} {:>9.3} {:>14} {:>7} {:>6}",
            s.trial,
            s.bone,
            s.variants,
            r.median,
            format!("{:.3} ({})", r.worst, r.worst_variant),
            t.median,
            format!("{:.3} ({})", t.worst, t.worst_variant),
            s.suspect,
            s.failed
        );
        if let Some([r, t]) = &s.smoothed {
            let _ = writeln!(
                out,
                "{:<17} {:<7} {:>8} {:>10.3} {:>14} {:>9.3} {:>14}",
                "  smoothed",
                "",
                "",
                r.median,
                format!("{:.3} ({})", r.worst, r.worst_variant),
                t.median,
                format!("{:.3} ({})", t.worst, t.worst_variant),
            );
        }
    }
    let _ = writeln!(
        out,
        "\nerrors as `biplane validate`: rotation angle of R_a^T R_b (deg), distance between \
         the centroids (mm); MAE over the frames; s/b-fr: tracking wall time per bone-frame \
         ({}, demo generation excluded){}",
        report.renderer,
        if report.cancelled { "; CANCELLED" } else { "" }
    );
    out
}

/// One variant's line for stderr: its errors per bone.
fn variant_line(done: usize, total: usize, rows: &[AccuracyRow]) -> String {
    let Some(first) = rows.first() else {
        return format!("[{done}/{total}]");
    };
    let bones: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "{} {:.3} deg {:.3} mm{}",
                r.bone,
                r.errors.rotation_mae_deg,
                r.errors.translation_mae_mm,
                r.smoothed.map_or_else(String::new, |s| format!(
                    " (smoothed {:.3} deg {:.3} mm)",
                    s.rotation_mae_deg, s.translation_mae_mm
                ))
            )
        })
        .collect();
    format!(
        "[{done}/{total}] {} variant {}: {} ({:.2} s per bone-frame)",
        first.trial,
        first.variant,
        bones.join(", "),
        first.seconds_per_bone_frame
    )
}

/// An optional `--frames A..B` (see [`parse_range`]), the error naming the option.
pub(crate) fn parse_frames(text: Option<&str>) -> anyhow::Result<Option<(usize, usize)>> {
    text.map(parse_range)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--frames: {e}"))
}

/// Runs `biplane bench accuracy`.
pub fn run(args: BenchAccuracy) -> anyhow::Result<()> {
    let variants =
        parse_variants(&args.variants).map_err(|e| anyhow::anyhow!("--variants: {e}"))?;
    let frames = parse_frames(args.frames.as_deref())?;
    let size = DemoSize::from_name(&args.size)
        .with_context(|| format!("--size {:?}: expected small or full", args.size))?;
    let settings = args
        .engine
        .settings
        .as_deref()
        .map(|f| {
            read_json(f, "registration settings", |text| {
                serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(text)
                    .map(|_| text.to_string())
            })
        })
        .transpose()?;
    let config = AccuracyConfig {
        trials: parse_trials(&args.trial)?,
        variants,
        only: args.only.as_deref().map(parse_factor).transpose()?,
        frames,
        size,
        bones: parse_bones(&args.bones),
        seed: args.seed,
        settings,
        preprocess: preprocess_options(args.engine.preprocess.as_deref())?,
        smooth: args.smooth,
        keep_poses: args.keep_poses,
    };
    let renderer = create_renderer(args.engine.backend)?;
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressBar::default();
    let mut last_demo = -1.0f32;
    let report = run_accuracy(&config, renderer.as_ref(), &cancel, &mut |p| match p {
        AccuracyProgress::Demo {
            trial,
            variant,
            message,
            fraction,
        } => {
            // Every quarter of a generation, not every slice.
            if *fraction < last_demo || *fraction - last_demo >= 0.25 || *fraction >= 1.0 {
                eprintln!(
                    "{} variant {variant}: {:3.0}% {message}",
                    trial.name(),
                    fraction * 100.0
                );
                last_demo = *fraction;
            }
        }
        AccuracyProgress::Track { event, .. } => bar.update(event),
        AccuracyProgress::Done { done, total, rows } => {
            eprintln!("\n{}", variant_line(*done, *total, rows));
            bar = ProgressBar::default();
            last_demo = -1.0;
        }
    })?;
    print_report(&report, args.json, format_accuracy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_are_inclusive_ranges_or_lists() {
        assert_eq!(
            parse_variants("1..10").unwrap(),
            (1..=10).collect::<Vec<_>>()
        );
        assert_eq!(parse_variants("1,3,5").unwrap(), [1, 3, 5]);
        assert_eq!(parse_variants("0, 4..6").unwrap(), [0, 4, 5, 6]);
        assert_eq!(parse_variants("7").unwrap(), [7]);
    }

    #[test]
    fn bad_variants_say_what_is_wrong() {
        let err = |t: &str| parse_variants(t).unwrap_err();
        assert!(
            err("1..x").contains("\"x\" is not a whole number"),
            "{}",
            err("1..x")
        );
        assert!(err("5..2").contains("runs backwards"), "{}", err("5..2"));
        assert!(err("1,,2").contains("empty item"), "{}", err("1,,2"));
        assert!(err("1..3,2").contains("variant 2 is given twice"));
        assert!(err("-1").contains("not a whole number"));
    }

    #[test]
    fn frames_are_one_inclusive_range() {
        assert_eq!(parse_range("0..10"), Ok((0, 10)));
        assert_eq!(parse_range("4"), Ok((4, 4)));
        assert!(parse_range("3..1").is_err());
        assert!(parse_range("0..").is_err());
        assert!(parse_trials("all").unwrap().len() == 2);
        assert!(parse_trials("wrist").is_err());
    }
}
