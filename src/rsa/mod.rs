//! Radiostereometric analysis (RSA): bone poses from metal beads seen in both X-ray views,
//! the reference method that 2D-3D registration is validated against, and the removal of the
//! beads from the images and the CT that the 2D-3D method sees.
//!
//! Pipeline (see `docs/RSA.md`): beads in the CT ([`ct_beads`]) give each bone's layout in
//! its CT frame; beads in every X-ray frame ([`detect`]) are matched across the views and to
//! the layout ([`correspond`]), aligned in time, triangulated, and Horn's method ([`horn`])
//! gives the CT -> lab pose with its fiducial registration error ([`pose`]). Instead of the
//! detected beads, markers tracked and labelled elsewhere can be the input ([`points`]):
//! XMALab's 2D points give the same bead tracks to the same fit; XMALab's 3D points give the
//! beads' lab positions to the same per-bone Horn fit, without triangulation. [`study`] runs it on a
//! loaded [`crate::model::Study`], [`run`] on a study file; [`inpaint`] removes beads from
//! frames and CT.

pub mod correspond;
pub mod ct_beads;
pub mod detect;
pub mod horn;
pub mod inpaint;
pub mod points;
pub mod pose;
pub mod run;
pub mod study;

pub use correspond::{StereoPoint, match_layout, stereo_candidates, triangulate};
pub use ct_beads::{CtBead, CtBeadSettings, find_ct_beads};
pub use detect::{BeadDetection, DetectSettings, bead_diameter_px, detect_beads};
pub use horn::{FitError, RigidFit, horn_fit};
pub use inpaint::{inpaint_ct, inpaint_frame, inpaint_radius_px};
pub use pose::{
    BeadTracks, BoneLayout, FrameObservation, RsaPose, RsaSettings, RsaStatus, fit_tracks,
    identify_tracks, solve_rsa,
};

use crate::error::LoadError;

/// Why RSA could not run.
#[derive(Debug, thiserror::Error)]
pub enum RsaError {
    /// A file could not be read or written.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The inputs do not fit together (no CT, unknown bone, too few beads, ...).
    #[error("{0}")]
    Setup(String),
}
