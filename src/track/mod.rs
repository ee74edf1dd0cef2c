//! Registration and tracking: X-ray pre-processing and filters, the objective that scores candidate poses
//! by rendering their DRRs in one batch, single-frame registration (CMA-ES, then a 1-D polish
//! about the long axis) and frame-by-frame tracking; [`run`] runs both on a study file.

pub mod axis_polish;
pub mod batch;
pub mod batch_manifest;
pub mod context;
pub mod drr_bench;
pub mod drr_export;
pub mod filters;
mod first_frame;
pub mod init;
mod long_axis_lock;
pub mod motion;
pub mod objective;
mod prediction;
pub mod preprocess;
pub mod protocol;
pub mod register;
pub mod run;
pub mod smooth;
pub mod tracker;
pub mod uncertainty;

pub use context::{TrackContext, bone_models};
pub use objective::{ExposureLag, Objective, ViewFrame, simultaneous_views};
pub use protocol::{Doubt, FrameResult, FrameStatus, TrackEvent, TrackJob};
pub use register::{
    FrameStart, LagSource, LevelShape, Registration, RegistrationSettings, RotationUnits, register,
    register_warm,
};
pub use tracker::track;
pub use uncertainty::{Uncertainty, estimate_uncertainty};

use crate::drr::DrrError;
use crate::error::LoadError;

/// What can stop a registration or a tracking run.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// Rendering failed.
    #[error("DRR rendering failed: {0}")]
    Drr(#[from] DrrError),
    /// A frame or file could not be read or written.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The bone projects into none of the views at its start pose.
    #[error("the bone is outside every view at its start pose")]
    OutOfView,
    /// The inputs do not fit together (unknown bone, missing start pose, frame range, ...).
    #[error("{0}")]
    Setup(String),
}

#[cfg(test)]
mod tests;
