//! The motion model's variance from the data: how far a bone's true trajectory departs from
//! constant velocity (or acceleration) per frame, along one of its axes, estimated from the
//! measured differences minus the part the measurement noise explains, robustly, so that a
//! fast event or a few bad frames do not inflate it; per principal axis of a bone's
//! rotations and translations, the first guess the smoother starts from ([`first_variances`]).

use super::trajectory::{BoneGeometry, Observation, Segment, difference_coefficients, differences};

/// The median of a chi-square variable with one degree of freedom.
const CHI2_1_MEDIAN: f64 = 0.454_936_423_119_572_8;

/// The smallest variance returned, as a fraction of the median noise variance of the
/// differences: where the measured differences are all explained by the noise, the motion
/// is smoother than the images can tell, and this keeps the smoother's reach finite (about
/// `(1 / FLOOR_RATIO)^(1 / (2 order))` frames: 5.6 frames for constant velocity).
pub const FLOOR_RATIO: f64 = 1e-3;

/// One measured difference along an axis: its value `a` (the order-th difference of the
/// measured trajectory, deg or mm) and the variance `noise` that the measurement noise alone
/// gives it (`sum_j c_j^2 sd_j^2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    /// The measured difference.
    pub value: f64,
    /// Its variance from the measurement noise alone.
    pub noise: f64,
}

/// The process variance `q` for which the normalised differences `a^2 / (q + noise)` have
/// the median of a chi-square with one degree of freedom (what they would have were the
/// differences Gaussian with variance `q + noise`), at least [`FLOOR_RATIO`] times the
/// median noise. A median is blind to up to half the differences being anything at all:
/// a dislocation, the quick start of a turn, a frame that slipped. `None` without any
/// difference.
pub fn process_variance(differences: &[Difference]) -> Option<f64> {
    if differences.is_empty() {
        return None;
    }
    let floor = noise_floor(differences);
    let normalised_median = |q: f64| {
        median(
            differences
                .iter()
                .map(|d| d.value * d.value / (q + d.noise).max(f64::MIN_POSITIVE))
                .collect(),
        )
    };
    if normalised_median(0.0) <= CHI2_1_MEDIAN {
        return Some(floor);
    }
    // The normalised median falls as q grows; at q = max a^2 / CHI2_1_MEDIAN every term is
    // below the target.
    let biggest = differences
        .iter()
        .map(|d| d.value * d.value)
        .fold(0.0, f64::max);
    let (mut lo, mut hi) = (0.0, biggest / CHI2_1_MEDIAN);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if normalised_median(mid) > CHI2_1_MEDIAN {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi.max(floor))
}

/// The smallest process variance of `differences`: [`FLOOR_RATIO`] times their median noise
/// variance (and above zero).
pub fn noise_floor(differences: &[Difference]) -> f64 {
    let median_noise = median(differences.iter().map(|d| d.noise).collect());
    (FLOOR_RATIO * median_noise).max(f64::MIN_POSITIVE)
}

/// The median of `values` (the mean of the middle two of an even count).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Per group (rotations, translations), a variance along each principal axis.
pub type GroupVariances = [[f64; 3]; 2];

/// The robust first guess of the process variance along each principal axis of rotations
/// and translations ([`process_variance`]) from every run of `order + 1` consecutive known
/// poses, and the floor of each ([`noise_floor`]).
pub fn first_variances(
    geometry: &BoneGeometry,
    pieces: &[Segment],
    order: usize,
) -> Option<(GroupVariances, GroupVariances)> {
    let c = difference_coefficients(order);
    let mut samples: [[Vec<Difference>; 3]; 2] = Default::default();
    for segment in pieces {
        for window in segment.observations.windows(order + 1) {
            let Some(poses) = window
                .iter()
                .map(Observation::pose)
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            let d = differences(geometry, &poses, order)[0];
            let axes = geometry.lab_axes(&poses[order / 2]);
            for g in 0..2 {
                let along = axes.transpose() * d[g];
                for (i, list) in samples[g].iter_mut().enumerate() {
                    let noise = window
                        .iter()
                        .zip(&c)
                        .map(|(o, cj)| match o {
                            Observation::Measured { sd, .. } => cj * cj * sd[3 * g + i].powi(2),
                            _ => 0.0,
                        })
                        .sum();
                    list.push(Difference {
                        value: along[i],
                        noise,
                    });
                }
            }
        }
    }
    let mut q = [[0.0; 3]; 2];
    let mut floor = [[0.0; 3]; 2];
    for g in 0..2 {
        for i in 0..3 {
            q[g][i] = process_variance(&samples[g][i])?;
            floor[g][i] = noise_floor(&samples[g][i]);
        }
    }
    Some((q, floor))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn recovers_the_motion_variance_under_noise_and_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let unit = Normal::new(0.0, 1.0).unwrap();
        // Motion variance 0.04, noise variance varying 0.01..0.09 from sample to sample.
        let mut diffs: Vec<Difference> = (0..4000)
            .map(|i| {
                let noise = 0.01 + 0.08 * ((i % 7) as f64 / 6.0);
                Difference {
                    value: unit.sample(&mut rng) * (0.04 + noise).sqrt(),
                    noise,
                }
            })
            .collect();
        let q = process_variance(&diffs).unwrap();
        assert!((q - 0.04).abs() < 0.006, "{q}");
        // A fifth of the differences are a fast event, 100 times the spread: the median
        // then sits at the 62.5th percentile of the others, so the estimate grows (about
        // 2.3 times here) but stays finite.
        for d in diffs.iter_mut().step_by(5) {
            d.value *= 100.0;
        }
        let q_events = process_variance(&diffs).unwrap();
        assert!(q_events > 0.04 && q_events < 0.12, "{q_events}");
    }

    #[test]
    fn differences_the_noise_explains_give_the_floor() {
        let diffs: Vec<Difference> = (0..50)
            .map(|i| Difference {
                value: 0.1 * ((i % 5) as f64 - 2.0) / 2.0,
                noise: 0.25,
            })
            .collect();
        assert_eq!(process_variance(&diffs), Some(FLOOR_RATIO * 0.25));
        assert_eq!(process_variance(&[]), None);
    }
}
