//! The `biplane` subcommands: [`args`] holds their clap definitions, and each `<command>.rs`
//! its `run`: the arguments turned into a library call, the result printed as text or JSON
//! (`--json`). `main.rs` parses the arguments and calls these.

pub mod accuracy;
pub mod app;
pub mod args;
pub mod batch;
pub mod bench;
pub mod bench_args;
pub mod calibrate;
pub mod capture;
pub mod compare;
pub mod demo;
pub mod drr;
pub mod export;
pub mod info;
pub mod init;
pub mod kinematics;
pub mod multict;
pub mod new_study;
pub mod progress;
pub mod register;
pub mod rsa;
pub mod scan;
pub mod settings;
pub mod smooth;
pub mod track;
pub mod validate;

use anyhow::Context as _;

/// Prints `value` as pretty JSON.
fn print_json(value: &impl serde::Serialize) -> anyhow::Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).context("serialising the report")?
    );
    Ok(())
}

/// Prints `report` as JSON or as its text rendering.
fn print_report<R: serde::Serialize>(
    report: &R,
    json: bool,
    text: impl Fn(&R) -> String,
) -> anyhow::Result<()> {
    if json {
        print_json(report)
    } else {
        print!("{}", text(report));
        Ok(())
    }
}
