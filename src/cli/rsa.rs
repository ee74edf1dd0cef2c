//! `biplane rsa STUDY --bones radius,ulna --out rsa.csv`: radiostereometric analysis of a
//! study ([`crate::rsa::run::run_rsa_from`]) on beads detected in the frames, on XMALab 2D
//! marker tracks with `--points-2d`, or on XMALab 3D marker points with `--points-3d`, its
//! report printed as text or JSON.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use anyhow::bail;

use super::args::Rsa;
use super::print_report;
use super::track::parse_bones;
use crate::io::xmalab_points::XmaPixels;
use crate::rsa::run::{Points2dInput, Points3dInput, RsaArgs, RsaInput, RsaReport, run_rsa_from};

/// Failed frames listed per bone in the text report; the JSON report has them all.
const FAILURES_SHOWN: usize = 3;

/// The report as text: one line per bone, then its first failed frames and, from 2D or 3D
/// points, which marker is which bead.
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
        let rays = if report.rays {
            format!(", rays within {:.3} mm", s.max_ray_mm)
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "  {bone}: {} beads, {} frames posed ({} flagged, {} failed), mean FRE {:.3} mm{rays}",
            s.layout_beads, s.posed, s.flagged, s.failed, s.mean_fre_mm
        );
        if !s.markers.is_empty() {
            let names: Vec<&str> = s
                .markers
                .iter()
                .map(|m| m.as_deref().unwrap_or("-"))
                .collect();
            let _ = writeln!(out, "    markers on its beads: {}", names.join(", "));
        }
        for f in s.failures.iter().take(FAILURES_SHOWN) {
            let _ = writeln!(out, "    frame {} failed: {}", f.frame, f.reason);
        }
        if s.failures.len() > FAILURES_SHOWN {
            let _ = writeln!(
                out,
                "    ... {} more failed frames",
                s.failures.len() - FAILURES_SHOWN
            );
        }
    }
    if !report.unused_markers.is_empty() {
        let _ = writeln!(
            out,
            "  markers on no bead: {}",
            report.unused_markers.join(", ")
        );
    }
    out
}

/// `MARKER=BONE` pairs as a map; a marker named twice is refused.
pub fn parse_marker_bones(pairs: &[String]) -> anyhow::Result<BTreeMap<String, String>> {
    let mut out = BTreeMap::new();
    for pair in pairs.iter().map(|p| p.trim()).filter(|p| !p.is_empty()) {
        let Some((marker, bone)) = pair.split_once('=') else {
            bail!("--marker-bone {pair:?} is not MARKER=BONE");
        };
        let (marker, bone) = (marker.trim(), bone.trim());
        if marker.is_empty() || bone.is_empty() {
            bail!("--marker-bone {pair:?} is not MARKER=BONE");
        }
        if out.insert(marker.to_string(), bone.to_string()).is_some() {
            bail!("--marker-bone names marker {marker:?} twice");
        }
    }
    Ok(out)
}

/// Runs `biplane rsa`: writes the pose CSV and prints the report, notes going to stderr.
pub fn run(args: Rsa) -> anyhow::Result<()> {
    let marker_bone = parse_marker_bones(&args.marker_bone)?;
    let input = if !args.points_3d.is_empty() {
        if !args.points_2d.is_empty() {
            bail!("--points-3d and --points-2d are two inputs; give one");
        }
        if args.points_one_based || args.points_y_up {
            bail!("--points-one-based and --points-y-up are for --points-2d (3D points are in mm)");
        }
        RsaInput::Points3d(Points3dInput {
            files: args.points_3d,
            marker_bone,
        })
    } else if args.points_2d.is_empty() {
        if !marker_bone.is_empty() || args.points_one_based || args.points_y_up {
            bail!(
                "--marker-bone, --points-one-based and --points-y-up need --points-2d (or \
                 --marker-bone --points-3d)"
            );
        }
        RsaInput::DetectBeads
    } else {
        RsaInput::Points2d(Points2dInput {
            files: args.points_2d,
            marker_bone,
            pixels: XmaPixels {
                one_based: args.points_one_based,
                y_up: args.points_y_up,
            },
        })
    };
    let rsa_args = RsaArgs {
        study: args.study,
        bones: parse_bones(&args.bones),
        out: args.out,
        bead_mm: args.bead_mm,
        beads_ct: args.beads_ct,
        from: args.from,
        to: args.to,
    };
    let (report, _) = run_rsa_from(&rsa_args, &input, &mut |msg| eprintln!("{msg}"))?;
    print_report(&report, args.json, format_rsa)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::args::{Cli, Command};
    use clap::Parser;

    /// `biplane rsa study.json` followed by `options`, parsed: the rsa arguments, or clap's
    /// error.
    fn parse_rsa(options: &[&str]) -> Result<Rsa, clap::Error> {
        let words = ["biplane", "rsa", "study.json"].iter().chain(options);
        let cli = Cli::try_parse_from(words)?;
        let Some(Command::Rsa(args)) = cli.command else {
            panic!("not rsa");
        };
        Ok(args)
    }

    #[test]
    fn the_points_options_parse() {
        let args = parse_rsa(&[
            "--points-2d",
            "a.csv",
            "--points-2d",
            "b.csv",
            "--marker-bone",
            "r1=radius,u1=ulna",
            "--marker-bone",
            "r2=radius",
            "--points-one-based",
        ])
        .unwrap();
        assert_eq!(args.points_2d.len(), 2);
        assert_eq!(args.marker_bone, ["r1=radius", "u1=ulna", "r2=radius"]);
        assert!(args.points_one_based && !args.points_y_up);
        assert_eq!(parse_marker_bones(&args.marker_bone).unwrap().len(), 3);
    }

    #[test]
    fn the_3d_points_options_parse_and_exclude_the_2d_ones() {
        let args = parse_rsa(&[
            "--points-3d",
            "a.csv",
            "--points-3d",
            "b.csv",
            "--marker-bone",
            "r1=radius",
        ])
        .unwrap();
        assert_eq!(args.points_3d.len(), 2);
        assert!(args.points_2d.is_empty());
        let both = parse_rsa(&["--points-3d", "a.csv", "--points-2d", "b.csv"]);
        assert!(both.is_err());
        let args = parse_rsa(&["--points-3d", "a.csv", "--points-y-up"]).unwrap();
        let err = run(args).unwrap_err().to_string();
        assert!(err.contains("--points-2d"), "{err}");
    }

    #[test]
    fn marker_bones_parse_and_bad_pairs_are_refused() {
        let got =
            parse_marker_bones(&["r1=radius".into(), " u1 = ulna ".into(), "".into()]).unwrap();
        assert_eq!(got["r1"], "radius");
        assert_eq!(got["u1"], "ulna");
        for bad in [vec!["r1"], vec!["=radius"], vec!["r1=radius", "r1=ulna"]] {
            let bad: Vec<String> = bad.into_iter().map(String::from).collect();
            assert!(parse_marker_bones(&bad).is_err(), "{bad:?}");
        }
    }
}
