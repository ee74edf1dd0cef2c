//! `biplane compare --a A.csv --b B.csv --study S [--landmarks L.json] [--trial2 A2.csv --b2
//! B2.csv] [--margin-deg 0.5] [--margin-mm 0.5] [--paired] [--json] [--out report.md]`: the
//! validation report of a study ([`crate::validation::study::compare`]) as Markdown or JSON.

use super::args::Compare;
use super::print_report;
use crate::io::atomic::write_atomic;
use crate::validation::format_markdown;
use crate::validation::study::{CompareArgs, compare};

/// Runs `biplane compare`: prints the report (Markdown or JSON), and writes the Markdown to
/// `--out` too.
pub fn run(args: Compare) -> anyhow::Result<()> {
    let compare_args = CompareArgs {
        a: args.a,
        b: args.b,
        study: args.study,
        landmarks: args.landmarks,
        trial2: args.trial2.zip(args.b2),
        margin_deg: args.margin_deg,
        margin_mm: args.margin_mm,
        paired: args.paired,
    };
    let report = compare(&compare_args)?;
    if let Some(out) = &args.out {
        write_atomic(out, format_markdown(&report).as_bytes())?;
    }
    print_report(&report, args.json, format_markdown)
}
