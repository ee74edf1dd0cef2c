//! [`KinematicsError`]: why a kinematic quantity cannot be computed from the data given (a bone
//! without voxels, a missing landmark or pose, a degenerate geometry, a bad parameter). The CLI
//! layer turns it into a [`crate::error::LoadError`] naming the file the bad input came from.

use crate::model::fit::PointCloudError;

/// A kinematic computation that cannot be done with the inputs given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// The bone is not in the labels, or no voxel carries its label.
    #[error("bone {bone:?} has no labelled voxels")]
    EmptyBone {
        /// The bone name.
        bone: String,
    },
    /// The labels do not lie on the CT grid.
    #[error("the bone labels do not lie on the CT grid (dims or affine differ)")]
    GridMismatch,
    /// A principal-axes or sphere fit that the points do not allow.
    #[error(transparent)]
    Fit(#[from] PointCloudError),
    /// A landmark a definition needs is not in the set.
    #[error("landmark {name:?} of bone {bone:?} is missing")]
    MissingLandmark {
        /// The bone the landmark belongs to.
        bone: String,
        /// The landmark name.
        name: String,
    },
    /// Points or axes that do not span what a definition needs (coincident landmarks,
    /// collinear points, a singular fit).
    #[error("{what} is degenerate: {why}")]
    Degenerate {
        /// What was being built.
        what: String,
        /// Why it failed.
        why: String,
    },
    /// A pose table holds no pose of a bone at all.
    #[error("no poses of bone {bone:?} (bones: {})", bones.join(", "))]
    NoPoses {
        /// The bone name.
        bone: String,
        /// The bones the table holds.
        bones: Vec<String>,
    },
    /// A bone has no pose in a frame that needs one.
    #[error("bone {bone:?} has no pose in frame {frame}")]
    MissingPose {
        /// The bone name.
        bone: String,
        /// The frame index.
        frame: usize,
    },
    /// A parameter out of its range (cutoff above Nyquist, too few key frames, ...).
    #[error("{what}: {why}")]
    BadParameter {
        /// Which parameter.
        what: &'static str,
        /// What is wrong with it.
        why: String,
    },
}

impl KinematicsError {
    /// A [`KinematicsError::Degenerate`] for `what` with the reason `why`.
    pub fn degenerate(what: impl Into<String>, why: impl Into<String>) -> Self {
        Self::Degenerate {
            what: what.into(),
            why: why.into(),
        }
    }

    /// A [`KinematicsError::BadParameter`] for `what` with the reason `why`.
    pub fn bad_parameter(what: &'static str, why: impl Into<String>) -> Self {
        Self::BadParameter {
            what,
            why: why.into(),
        }
    }
}
