//! `biplane drr`: renders the DRR of one bone (or all) of a study at a pose and writes it as a
//! 16-bit PNG, or draws the DRR's edges over the X-ray frame (`--overlay`, 8-bit RGB PNG).

use super::args::Drr;
use crate::drr::create_renderer;
use crate::track::drr_export::{DrrArgs, run_drr};

/// Runs `biplane drr`: writes the PNG and prints where, the renderer and the largest line
/// integral.
pub fn run(args: Drr) -> anyhow::Result<()> {
    let renderer = create_renderer(args.backend)?;
    let args = DrrArgs {
        study: args.study,
        bone: args.bone,
        frame: args.frame,
        view: args.view,
        poses: args.pose,
        size: args.size,
        overlay: args.overlay,
        out: args.out,
    };
    let max = run_drr(&args, renderer.as_ref())?;
    println!(
        "{} ({}; largest line integral {max:.3})",
        args.out.display(),
        renderer.description()
    );
    Ok(())
}
