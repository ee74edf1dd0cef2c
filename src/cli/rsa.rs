//! `biplane rsa STUDY --bones radius,ulna --out rsa.csv`: radiostereometric analysis of a
//! study ([`crate::rsa::run::run_rsa`]), its report printed as text or JSON.

use std::fmt::Write as _;

use super::args::Rsa;
use super::print_report;
use super::track::parse_bones;
use crate::rsa::run::{RsaArgs, RsaReport, run_rsa};

/// The report as text: one line per bone.
pub fn format_rsa(report: &RsaReport) -> String {
    let mut out = format!(
        "{}: {} frames, bead {:.2} / {:.2} px, {:.1} s\n",
        report.out.display(),
        report.frames,
        report.bead_px[0],
        report.bead_px[1],
        report.seconds
    );
    for (bone, s) in &report.bones {
        let _ = writeln!(
            out,
            "  {bone}: {} beads, {} frames posed ({} flagged, {} failed), mean FRE {:.3} mm, rays within {:.3} mm",
            s.layout_beads, s.posed, s.flagged, s.failed, s.mean_fre_mm, s.max_ray_mm
        );
    }
    out
}

/// Runs `biplane rsa`: writes the pose CSV and prints the report, notes going to stderr.
pub fn run(args: Rsa) -> anyhow::Result<()> {
    let rsa_args = RsaArgs {
        study: args.study,
        bones: parse_bones(&args.bones),
        out: args.out,
        bead_mm: args.bead_mm,
        beads_ct: args.beads_ct,
        from: args.from,
        to: args.to,
    };
    let (report, _) = run_rsa(&rsa_args, &mut |msg| eprintln!("{msg}"))?;
    print_report(&report, args.json, format_rsa)
}
