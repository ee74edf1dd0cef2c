//! The synthetic arm phantom and the biplane X-ray simulator that film it: the demo studies
//! and their ground truth. The registration code never calls into this module; it reads only
//! the files [`write_demo`] writes.
//!
//! Pipeline: continuous shapes ([`sdf`], [`shapes`], [`anatomy`]) -> CT and labels by
//! supersampled voxelisation, and finer grids for the simulator ([`voxelize`]) -> poses over
//! time ([`motion`]) -> polychromatic fluoroscopy of each view ([`carm`], [`spectrum`],
//! [`xray_sim`]) -> the study folder ([`demo`]).

pub mod anatomy;
pub mod cache;
pub mod carm;
pub mod demo;
pub mod motion;
pub mod rng;
pub mod sdf;
pub mod shapes;
pub mod spectrum;
pub mod variant;
pub mod voxelize;
pub mod xray_sim;

pub use demo::{DemoOptions, DemoSize, DemoSummary, write_demo};
pub use motion::Trial;
pub use variant::Variant;
