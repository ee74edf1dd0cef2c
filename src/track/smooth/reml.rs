//! The smoother's variances from the data: the process variances of the motion model (and,
//! when asked, a factor on each principal axis's measured variances) that maximise the
//! restricted likelihood (REML) of a bone's measured poses at its current trajectory,
//! searched one at a time by golden section on their logarithms (`docs/SMOOTHING.md`).

use super::solve::{SegmentState, Variances};
use super::trajectory::{BoneGeometry, Segment};

/// Golden-section steps on the logarithm of each variance or factor searched.
const GOLDEN_STEPS: usize = 40;

/// The factors [`super::NoiseScale::Fitted`] may put on a measured variance.
const NOISE_FACTOR_RANGE: (f64, f64) = (1e-3, 1e2);

/// The process variances (and with `fit_noise` the factors on the measured variances) that
/// maximise the restricted likelihood of the measured poses at the segments' current
/// trajectories and weights, starting from `v`, each searched in turn (two sweeps) by golden
/// section on its logarithm, the process variances between `floor` and `ceiling`, the
/// factors within [`NOISE_FACTOR_RANGE`].
pub(super) fn reml_variances(
    geometry: &BoneGeometry,
    pieces: &[Segment],
    states: &[SegmentState],
    (order, fit_noise): (usize, bool),
    mut v: Variances,
    (floor, ceiling): ([[f64; 3]; 2], [[f64; 3]; 2]),
) -> Variances {
    let (low, high) = NOISE_FACTOR_RANGE;
    for g in 0..2 {
        let deviance = |trial: &Variances| {
            states
                .iter()
                .zip(pieces)
                .map(|(s, seg)| s.restricted_deviance(geometry, seg, order, trial, g))
                .sum::<f64>()
        };
        for _sweep in 0..2 {
            for i in 0..3 {
                let process = |log_q: f64| {
                    let mut trial = v;
                    trial.process[g][i] = log_q.exp();
                    deviance(&trial)
                };
                v.process[g][i] =
                    golden_minimum(process, floor[g][i].ln(), ceiling[g][i].ln()).exp();
                if fit_noise {
                    let noise = |log_s: f64| {
                        let mut trial = v;
                        trial.noise[g][i] = log_s.exp();
                        deviance(&trial)
                    };
                    v.noise[g][i] = golden_minimum(noise, low.ln(), high.ln()).exp();
                }
            }
        }
    }
    v
}

/// The minimum of `f` on `[lo, hi]` by golden section ([`GOLDEN_STEPS`] steps).
fn golden_minimum(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let mut a = hi - r * (hi - lo);
    let mut b = lo + r * (hi - lo);
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..GOLDEN_STEPS {
        if fa <= fb {
            hi = b;
            b = a;
            fb = fa;
            a = hi - r * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + r * (hi - lo);
            fb = f(b);
        }
    }
    0.5 * (lo + hi)
}
