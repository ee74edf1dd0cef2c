//! The final 1-D search of a registration about the bone's own long axis. A slender bone's
//! turn about that axis changes its projections a hundred times less than the other five
//! degrees of freedom (`biplane bench scan`), so CMA-ES, started with one step for all six,
//! stops long before it has walked down that flat valley. A grid of turns on a fine pyramid
//! level (extended past an end that holds the minimum) and a least-squares parabola through
//! the best of them find the valley's floor in about ten evaluations.

use glam::DVec3;

use crate::model::Pose;
use crate::optim::parabola_vertex;

use super::TrackError;
use super::objective::Objective;

/// Grid points either side of the centre.
const HALF_GRID: usize = 4;

/// Times the grid is extended by [`HALF_GRID`] points past an end that holds the minimum.
const EXTENSIONS: usize = 2;

/// A pose and its cost after the polish, and the evaluations it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polished {
    /// Best pose found (CT -> lab); the start when nothing beat it.
    pub pose: Pose,
    /// Its cost on `objective`.
    pub cost: f64,
    /// Views `cost` sums over.
    pub views: usize,
    /// Objective evaluations spent.
    pub evaluations: usize,
    /// Whether the minimum still lay at an end of the extended grid: the turn about the
    /// axis is not pinned down (the valley has no floor within reach, or the search that
    /// came before it went far astray).
    pub unresolved: bool,
}

/// Turns about `axis_lab` (unit, lab) through the objective's pivot on a grid `half_width_deg`
/// either side of the objective's start pose, extends the grid past an end that holds the
/// minimum, and returns the best pose seen. `objective` must use plain degree parameters
/// about lab axes ([`crate::optim::PoseParameters::new`]).
pub fn polish_about_axis(
    objective: &mut Objective<'_>,
    axis_lab: DVec3,
    half_width_deg: f64,
) -> Result<Polished, TrackError> {
    let step = half_width_deg / HALF_GRID as f64;
    let grid: Vec<f64> = (-(HALF_GRID as i32)..=HALF_GRID as i32)
        .map(|i| f64::from(i) * step)
        .collect();
    // (offset deg, cost), kept sorted by offset.
    let mut tried = turn_costs(objective, axis_lab, &grid)?;
    for _ in 0..EXTENSIONS {
        let best = argmin(&tried);
        let dir = match best {
            0 => -1.0,
            b if b == tried.len() - 1 => 1.0,
            _ => break,
        };
        let edge = tried[best].0;
        let more: Vec<f64> = (1..=HALF_GRID)
            .map(|i| edge + dir * i as f64 * step)
            .collect();
        tried.extend(turn_costs(objective, axis_lab, &more)?);
        tried.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let best = argmin(&tried);
    let unresolved = best == 0 || best == tried.len() - 1;
    let mut evaluations = tried.len();
    // The five grid points nearest the best one (fewer at the ends of the grid).
    let lo = best.saturating_sub(2).min(tried.len() - 5);
    let (xs, ys): (Vec<f64>, Vec<f64>) = tried[lo..lo + 5].iter().copied().unzip();
    if let Some(vertex) = parabola_vertex(&xs, &ys) {
        let (first, last) = (tried[0].0, tried[tried.len() - 1].0);
        let vertex = vertex.clamp(first - step, last + step);
        tried.extend(turn_costs(objective, axis_lab, &[vertex])?);
        evaluations += 1;
    }
    let (offset, cost) = tried[argmin(&tried)];
    Ok(Polished {
        pose: objective.params().pose(&turn(axis_lab, offset)),
        cost,
        views: objective.view_count(),
        evaluations,
        unresolved,
    })
}

/// The parameter vector of a turn of `deg` about `axis` (degree parameters).
fn turn(axis: DVec3, deg: f64) -> Vec<f64> {
    let r = axis * deg;
    vec![r.x, r.y, r.z, 0.0, 0.0, 0.0]
}

/// `(offset, cost)` of the turns `offsets` (deg) about `axis`, rendered as one batch.
fn turn_costs(
    objective: &mut Objective<'_>,
    axis: DVec3,
    offsets: &[f64],
) -> Result<Vec<(f64, f64)>, TrackError> {
    let population: Vec<Vec<f64>> = offsets.iter().map(|&d| turn(axis, d)).collect();
    let costs = objective.costs(&population)?;
    Ok(offsets.iter().copied().zip(costs).collect())
}

/// Index of the `(offset, cost)` of smallest cost (NaN never wins).
fn argmin(tried: &[(f64, f64)]) -> usize {
    tried
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .map_or(0, |(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmin_skips_nan() {
        assert_eq!(
            argmin(&[(0.0, 3.0), (1.0, f64::NAN), (2.0, 1.0), (3.0, 2.0)]),
            2
        );
    }
}
