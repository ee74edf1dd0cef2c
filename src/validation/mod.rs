//! Validation of one pose set against another (2D-3D against RSA, a tracking run against
//! the demo's truth) and of the repeatability between two trials: per-frame differences in
//! the bones' anatomical frames ([`errors`]), their statistics and the two one-sided tests
//! ([`stats`]), and the report as Markdown and JSON ([`report`]). Definitions:
//! `docs/VALIDATION.md`. Degrees and millimetres.

pub mod errors;
pub mod report;
pub mod stats;

pub use errors::{ANATOMICAL_ROWS, BoneFrame, PoseDifference};
pub use report::{CompareReport, format_markdown};
pub use stats::{ErrorStats, Tost, TostDesign};
