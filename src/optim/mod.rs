//! Optimisation: a CMA-ES with an ask/tell interface so that a whole population is evaluated
//! in one batch (one rayon job or one GPU dispatch for all its DRRs). The optimiser knows
//! nothing about poses or images; `track` maps its parameter vectors to poses. Also the
//! vertex of a least-squares parabola, for 1-D searches along one parameter.

mod cmaes;
mod parabola;
mod pose_params;

pub use cmaes::{CmaEs, CmaOptions, Minimum, StopCriteria, StopReason, minimize};
pub use parabola::parabola_vertex;
pub use pose_params::PoseParameters;
