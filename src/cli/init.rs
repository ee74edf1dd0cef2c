//! `biplane init`: finds the poses of bones in one frame from the study alone, or from clicks
//! ([`crate::track::init::run::run_init`]), writes the best pose of each as a pose CSV for
//! `track --init`, and prints per bone the candidates, their costs and the margin between the
//! two best (an ambiguous result is said so); progress on stderr. Also `biplane bench init`
//! ([`crate::validation::init_bench`]).

use std::path::Path;

use glam::DVec2;

use super::accuracy::parse_trials;
use super::args::InitPose;
use super::bench_args::BenchInit;
use super::print_json;
use super::track::bone_selection;
use crate::drr::DrrRenderer;
use crate::phantom::DemoSize;
use crate::track::RegistrationSettings;
use crate::track::init::InitOptions;
use crate::track::init::run::{self as track_init, InitJob, InitReport, run_init};
use crate::track::preprocess::PreprocessOptions;
use crate::track::run::Init;
use crate::validation::init_bench::{InitBenchConfig, run_init_bench};

/// Runs `biplane init`.
pub fn run(args: InitPose) -> anyhow::Result<()> {
    let (renderer, settings, preprocess) = args.engine.setup(&args.study)?;
    let clicks = args
        .click
        .iter()
        .map(|c| parse_click(c))
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let bones = bone_selection("--bone", Some(&args.bone))?;
    let job = InitJob {
        bones: &bones,
        frame: args.frame,
        clicks: &clicks,
        options: InitOptions {
            candidates: args.candidates.max(1),
            seed: args.seed,
            ..parse_options(args.options.as_deref())?
        },
        settings: &settings,
        preprocess,
    };
    let report = run_init(
        &args.study,
        &job,
        renderer.as_ref(),
        Some(&args.out),
        args.truth.as_deref(),
        None,
        &mut stderr_progress(),
    )?;
    eprintln!();
    if args.json {
        return print_json(&report);
    }
    print_report(&report);
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Runs `biplane bench init` and prints its table.
pub fn run_bench(args: BenchInit) -> anyhow::Result<()> {
    let trials = parse_trials(&args.trial)?;
    let size = DemoSize::from_name(&args.size)
        .ok_or_else(|| anyhow::anyhow!("--size {:?}: expected small or full", args.size))?;
    let (automatic, assisted) = match args.mode.as_str() {
        "automatic" => (true, false),
        "assisted" => (false, true),
        "both" => (true, true),
        other => anyhow::bail!("--mode {other:?}: expected automatic, assisted or both"),
    };
    let options = parse_options(args.options.as_deref())?;
    let bones = if args.bones == "all" {
        Vec::new()
    } else {
        args.bones
            .split(',')
            .map(|s| s.trim().to_string())
            .collect()
    };
    let config = InitBenchConfig {
        trials,
        size,
        frames: args.frames,
        bones,
        automatic,
        assisted,
        click_px: args.click_px,
        seed: args.seed,
        options,
        settings: args.settings.clone(),
    };
    let bench = run_init_bench(&config, &mut |line| eprintln!("{line}"))?;
    if args.json {
        return print_json(&bench);
    }
    println!(
        "after the search, the registration as `track --init` starts it (the bones of a frame \
         together); the search's own median error in brackets"
    );
    println!(
        "{:<18} {:<8} {:<10} {:>3} {:>8} {:>9} {:>9} {:>17} {:>9} {:>15}",
        "trial",
        "bone",
        "mode",
        "n",
        "success",
        "med deg",
        "med mm",
        "(search deg/mm)",
        "med s",
        "failed flagged"
    );
    for r in &bench.rows {
        println!(
            "{:<18} {:<8} {:<10} {:>3} {:>7.0}% {:>9.3} {:>9.3} {:>17} {:>9.1} {:>15}",
            r.trial,
            r.bone,
            r.mode,
            r.n,
            100.0 * r.success,
            r.median_error[0],
            r.median_error[1],
            format!(
                "({:.2}/{:.2})",
                r.median_search_error[0], r.median_search_error[1]
            ),
            r.median_seconds,
            format!("{} of {}", r.failed_flagged[0], r.failed_flagged[1])
        );
    }
    Ok(())
}

/// The start of `track` or `register` without `--init` ([`track_init::default_start`]), its
/// notes and the search's progress on stderr.
pub fn default_start(
    study: &Path,
    bones: &[String],
    frame: usize,
    settings: &RegistrationSettings,
    preprocess: PreprocessOptions,
    renderer: &dyn DrrRenderer,
    out: Option<&Path>,
) -> anyhow::Result<Init> {
    let job = InitJob::automatic(bones, frame, settings, preprocess);
    let mut progress = stderr_progress();
    // The progress line is redrawn in place: a note after it starts on a line of its own.
    let searched = std::cell::Cell::new(false);
    let init = track_init::default_start(
        study,
        &job,
        renderer,
        out,
        None,
        &mut |note| {
            if searched.replace(false) {
                eprintln!();
            }
            eprintln!("{note}");
        },
        &mut |bone, stage, f| {
            searched.set(true);
            progress(bone, stage, f)
        },
    )?;
    init.ok_or_else(|| anyhow::anyhow!("the start pose search was cancelled"))
}

/// `--options`: a JSON object of [`InitOptions`] fields over the defaults.
pub fn parse_options(json: Option<&str>) -> anyhow::Result<InitOptions> {
    json.map_or_else(
        || Ok(InitOptions::default()),
        |j| serde_json::from_str(j).map_err(|e| anyhow::anyhow!("--options: {e}")),
    )
}

/// A progress line on stderr per bone and stage (redrawn in place).
fn stderr_progress() -> impl FnMut(&str, &str, f32) {
    let mut last = String::new();
    move |bone, stage, f| {
        let line = format!("{bone}: {stage} {:>3.0}%", 100.0 * f);
        if line != last {
            eprint!("\r{line}          ");
            last = line;
        }
    }
}

/// Parses `VIEW=U,V`.
pub fn parse_click(text: &str) -> Result<(String, DVec2), String> {
    let bad = || format!("--click {text:?}: expected VIEW=U,V (pixels), e.g. AP=512,300");
    let (view, uv) = text.split_once('=').ok_or_else(bad)?;
    let (u, v) = uv.split_once(',').ok_or_else(bad)?;
    let num = |s: &str| s.trim().parse::<f64>().ok().filter(|x| x.is_finite());
    match (num(u), num(v)) {
        (Some(u), Some(v)) if !view.trim().is_empty() => {
            Ok((view.trim().to_string(), DVec2::new(u, v)))
        }
        _ => Err(bad()),
    }
}

/// The text report: a line per bone and candidate.
fn print_report(report: &InitReport) {
    println!("frame {}", report.frame);
    for b in &report.bones {
        let margin = b.margin.map_or("one distinct candidate".to_string(), |m| {
            format!("margin {m:.4}")
        });
        println!(
            "{} ({}): {:.1} s (search {:.1} s, refine {:.1} s, {} poses scored), {margin}{}",
            b.bone,
            b.mode,
            b.seconds,
            b.stage_seconds[0],
            b.stage_seconds[1],
            b.poses_scored,
            if b.ambiguous {
                ": AMBIGUOUS, the two best poses score alike; check them in the app or click the bone"
            } else {
                ""
            }
        );
        for (i, k) in b.candidates.iter().enumerate() {
            let error = k.error.map_or(String::new(), |e| {
                format!(", {:.3} deg / {:.3} mm from the truth", e[0], e[1])
            });
            println!(
                "  {}: cost {:.4} ({:.1} s){error}",
                i + 1,
                k.cost,
                k.seconds
            );
        }
        for t in &b.truth_stages {
            println!(
                "  {}: nearest the truth #{} of {}, {:.1} deg / {:.1} mm",
                t.stage, t.nearest_rank, t.kept, t.nearest[0], t.nearest[1]
            );
        }
    }
    for pair in &report.end_to_end {
        println!("WARNING: {}", pair.warning());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clicks_parse_or_say_what_they_expect() {
        assert_eq!(
            parse_click("AP=512.5,300").unwrap(),
            ("AP".to_string(), DVec2::new(512.5, 300.0))
        );
        for bad in ["AP", "AP=1", "=1,2", "AP=x,2", "AP=1,inf"] {
            assert!(parse_click(bad).unwrap_err().contains("VIEW=U,V"), "{bad}");
        }
    }
}
