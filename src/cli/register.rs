//! `biplane register`: registers one bone in one frame ([`crate::track::run::run_register`]) and
//! prints the pose, the cost and, for a demo study, the error against the truth.

use super::args::Register;
use super::init::default_start;
use super::print_json;
use crate::track::run::{Init, run_register};

/// Runs `biplane register`.
pub fn run(args: Register) -> anyhow::Result<()> {
    let (renderer, settings, preprocess) = args.engine.setup(&args.study)?;
    let init = match &args.init {
        Some(text) => Init::parse(text).map_err(anyhow::Error::msg)?,
        None => default_start(
            &args.study,
            std::slice::from_ref(&args.bone),
            args.frame,
            &settings,
            preprocess,
            renderer.as_ref(),
            None,
        )?,
    };
    let r = run_register(
        &args.study,
        &args.bone,
        args.frame,
        &init,
        args.seed,
        &settings,
        preprocess,
        renderer.as_ref(),
    )?;
    if args.json {
        return print_json(&r);
    }
    println!(
        "{} frame {}: cost {:.4}, {} evaluations, {:.2} s",
        r.bone, r.frame, r.cost, r.evaluations, r.seconds
    );
    for row in r.pose.chunks(4) {
        println!(
            "  {:>12.6} {:>12.6} {:>12.6} {:>12.4}",
            row[0], row[1], row[2], row[3]
        );
    }
    if let (Some(s), Some(e)) = (r.start_error, r.error) {
        println!(
            "error vs truth: start {:.3} deg / {:.3} mm -> {:.3} deg / {:.3} mm",
            s[0], s[1], e[0], e[1]
        );
    }
    Ok(())
}
