//! CMA-ES (Hansen's (mu/mu_w, lambda) evolution strategy with cumulative step-size adaptation
//! and rank-one + rank-mu covariance updates, as in "The CMA Evolution Strategy: A Tutorial",
//! 2016), with box bounds and a seeded generator.
//!
//! Written here rather than taken from the `cmaes` crate because that crate evaluates
//! individuals one call at a time, while DRR rendering needs the whole population in one call
//! (DESIGN.md §4). The linear algebra (symmetric eigendecomposition) comes from nalgebra.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Settings of one CMA-ES run.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaOptions {
    /// Population size lambda; `None` uses the default `4 + floor(3 ln n)`.
    pub population: Option<usize>,
    /// Seed of the random generator (same seed, same run).
    pub seed: u64,
    /// Per-parameter lower bounds (empty: unbounded).
    pub lower: Vec<f64>,
    /// Per-parameter upper bounds (empty: unbounded).
    pub upper: Vec<f64>,
    /// Starting shape of the search distribution, an `n x n` covariance (row-major, e.g. the
    /// [`Minimum::shape`] of an earlier run on a similar problem: a warm start that need not
    /// learn the problem's conditioning again); scaled to trace `n`, so `sigma` keeps its
    /// meaning as the mean step. `None` (or one that is not symmetric positive definite): the
    /// identity.
    pub shape: Option<Vec<f64>>,
}

impl Default for CmaOptions {
    fn default() -> Self {
        Self {
            population: None,
            seed: 1,
            lower: Vec::new(),
            upper: Vec::new(),
            shape: None,
        }
    }
}

/// When to stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopCriteria {
    /// Most generations.
    pub max_generations: usize,
    /// Stop when `sigma * sqrt(max diag C)` falls below this (parameter units).
    pub tol_x: f64,
    /// Stop when the best values of the last 10 generations span less than this.
    pub tol_fun: f64,
}

impl Default for StopCriteria {
    fn default() -> Self {
        Self {
            max_generations: 200,
            tol_x: 1e-3,
            tol_fun: 1e-6,
        }
    }
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// Step size below `tol_x`.
    TolX,
    /// Best values flat within `tol_fun`.
    TolFun,
    /// `max_generations` reached.
    MaxGenerations,
    /// The cancel flag was raised.
    Cancelled,
}

/// The result of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    /// Best point seen.
    pub point: Vec<f64>,
    /// Its value.
    pub value: f64,
    /// Generations run.
    pub generations: usize,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub reason: StopReason,
    /// The final covariance of the search distribution, row-major, scaled to trace `n` (see
    /// [`CmaOptions::shape`]).
    pub shape: Vec<f64>,
}

/// State of a CMA-ES run. Call [`CmaEs::ask`] for a population, evaluate it, then
/// [`CmaEs::tell`] the values (lower is better).
pub struct CmaEs {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    c: DMatrix<f64>,
    b: DMatrix<f64>,
    d: DVector<f64>,
    pc: DVector<f64>,
    ps: DVector<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    rng: ChaCha8Rng,
    population: Vec<Vec<f64>>,
    generation: usize,
    evaluations: usize,
    best: Option<(Vec<f64>, f64)>,
    recent_best: Vec<f64>,
}

impl CmaEs {
    /// A run starting at `mean` with step size `sigma` (parameter units).
    pub fn new(mean: &[f64], sigma: f64, options: &CmaOptions) -> Self {
        let n = mean.len().max(1);
        let nf = n as f64;
        let lambda = options
            .population
            .unwrap_or(4 + (3.0 * nf.ln()).floor() as usize)
            .max(2);
        let mu = lambda / 2;
        let raw: Vec<f64> = (0..mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - ((i + 1) as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let mut es = Self {
            n,
            lambda,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean: DVector::from_column_slice(mean),
            sigma,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            lower: options.lower.clone(),
            upper: options.upper.clone(),
            rng: ChaCha8Rng::seed_from_u64(options.seed),
            population: Vec::new(),
            generation: 0,
            evaluations: 0,
            best: None,
            recent_best: Vec::new(),
        };
        if let Some(c) = options.shape.as_deref().and_then(|c| trace_scaled(c, n)) {
            es.c = c;
            es.decompose();
        }
        es
    }

    /// The covariance of the search distribution, row-major, scaled to trace `n`.
    pub fn shape(&self) -> Vec<f64> {
        // nalgebra stores columns: the transpose's storage is the matrix's rows.
        trace_scaled(self.c.transpose().as_slice(), self.n).map_or_else(
            || DMatrix::<f64>::identity(self.n, self.n).as_slice().to_vec(),
            |c| c.transpose().as_slice().to_vec(),
        )
    }

    /// Population size.
    pub fn lambda(&self) -> usize {
        self.lambda
    }

    /// Current mean of the search distribution.
    pub fn mean(&self) -> Vec<f64> {
        self.mean.iter().copied().collect()
    }

    /// Current overall step size.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Generations completed.
    pub fn generation(&self) -> usize {
        self.generation
    }

    /// Objective evaluations told so far.
    pub fn evaluations(&self) -> usize {
        self.evaluations
    }

    /// Best point and value told so far.
    pub fn best(&self) -> Option<(&[f64], f64)> {
        self.best.as_ref().map(|(p, v)| (p.as_slice(), *v))
    }

    /// Samples a new population (within the bounds: resampled up to 20 times, then clamped).
    pub fn ask(&mut self) -> &[Vec<f64>] {
        let bd = &self.b * DMatrix::from_diagonal(&self.d);
        self.population.clear();
        for _ in 0..self.lambda {
            let mut x = DVector::zeros(self.n);
            for attempt in 0..20 {
                let z = DVector::from_fn(self.n, |_, _| StandardNormal.sample(&mut self.rng));
                x = &self.mean + self.sigma * (&bd * z);
                if self.inside(&x) || attempt == 19 {
                    break;
                }
            }
            self.clamp(&mut x);
            self.population.push(x.iter().copied().collect());
        }
        &self.population
    }

    fn inside(&self, x: &DVector<f64>) -> bool {
        x.iter().enumerate().all(|(i, v)| {
            self.lower.get(i).is_none_or(|lo| v >= lo) && self.upper.get(i).is_none_or(|hi| v <= hi)
        })
    }

    fn clamp(&self, x: &mut DVector<f64>) {
        for (i, v) in x.iter_mut().enumerate() {
            if let Some(lo) = self.lower.get(i) {
                *v = v.max(*lo);
            }
            if let Some(hi) = self.upper.get(i) {
                *v = v.min(*hi);
            }
        }
    }

    /// Updates the distribution from the values of the last [`CmaEs::ask`] population (same
    /// order; NaN counts as worst).
    pub fn tell(&mut self, values: &[f64]) {
        let values: Vec<f64> = values
            .iter()
            .map(|v| if v.is_nan() { f64::INFINITY } else { *v })
            .collect();
        let mut order: Vec<usize> = (0..self.population.len().min(values.len())).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let Some(&first) = order.first() else { return };
        self.evaluations += order.len();
        if self.best.as_ref().is_none_or(|(_, v)| values[first] < *v) {
            self.best = Some((self.population[first].clone(), values[first]));
        }
        self.recent_best.push(values[first]);
        let ys: Vec<DVector<f64>> = order
            .iter()
            .take(self.weights.len())
            .map(|&i| (DVector::from_column_slice(&self.population[i]) - &self.mean) / self.sigma)
            .collect();
        let yw = ys
            .iter()
            .zip(&self.weights)
            .fold(DVector::zeros(self.n), |acc, (y, w)| acc + y * *w);
        self.mean += self.sigma * &yw;
        // C^{-1/2} yw = B D^{-1} B^T yw
        let inv_sqrt =
            &self.b * DMatrix::from_diagonal(&self.d.map(|d| 1.0 / d)) * self.b.transpose();
        self.ps = (1.0 - self.cs) * &self.ps
            + (self.cs * (2.0 - self.cs) * self.mueff).sqrt() * (inv_sqrt * &yw);
        let g = (self.generation + 1) as f64;
        let ps_norm = self.ps.norm();
        let hsig = ps_norm / (1.0 - (1.0 - self.cs).powf(2.0 * g)).sqrt() / self.chi_n
            < 1.4 + 2.0 / (self.n as f64 + 1.0);
        let hsig = if hsig { 1.0 } else { 0.0 };
        self.pc = (1.0 - self.cc) * &self.pc
            + hsig * (self.cc * (2.0 - self.cc) * self.mueff).sqrt() * &yw;
        let rank_mu = ys
            .iter()
            .zip(&self.weights)
            .fold(DMatrix::zeros(self.n, self.n), |acc, (y, w)| {
                acc + *w * y * y.transpose()
            });
        let rank_one =
            &self.pc * self.pc.transpose() + (1.0 - hsig) * self.cc * (2.0 - self.cc) * &self.c;
        self.c = (1.0 - self.c1 - self.cmu) * &self.c + self.c1 * rank_one + self.cmu * rank_mu;
        self.sigma *= ((self.cs / self.damps) * (ps_norm / self.chi_n - 1.0)).exp();
        self.decompose();
        self.generation += 1;
    }

    /// Refreshes B and D from C (symmetrised; eigenvalues floored to stay positive).
    fn decompose(&mut self) {
        let sym = (&self.c + self.c.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|v| v.max(1e-20).sqrt());
        self.c = &self.b * DMatrix::from_diagonal(&self.d.map(|d| d * d)) * self.b.transpose();
    }

    /// The criterion met now, if any.
    pub fn stop_reason(&self, stop: &StopCriteria) -> Option<StopReason> {
        let spread = self.sigma * self.c.diagonal().max().sqrt();
        if spread < stop.tol_x {
            return Some(StopReason::TolX);
        }
        let last = &self.recent_best[self.recent_best.len().saturating_sub(10)..];
        if last.len() == 10 {
            let (lo, hi) = last
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            if hi - lo < stop.tol_fun {
                return Some(StopReason::TolFun);
            }
        }
        (self.generation >= stop.max_generations).then_some(StopReason::MaxGenerations)
    }
}

/// `c` (`n x n`, row-major) as a matrix scaled to trace `n`, if it is finite, symmetric and
/// positive definite.
fn trace_scaled(c: &[f64], n: usize) -> Option<DMatrix<f64>> {
    if c.len() != n * n || c.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let m = DMatrix::from_row_slice(n, n, c);
    let scale = m.trace();
    let symmetric = (&m - m.transpose()).amax() <= 1e-9 * m.amax();
    if !(scale > 0.0 && symmetric && SymmetricEigen::new(m.clone()).eigenvalues.min() > 0.0) {
        return None;
    }
    Some(m * (n as f64 / scale))
}

/// Minimises a batch objective (`f` gets a whole population, returns one value per member)
/// from `start` with step `sigma`. `cancel` is checked before every generation, so a raised
/// flag ends the run within one generation.
pub fn minimize(
    mut f: impl FnMut(&[Vec<f64>]) -> Vec<f64>,
    start: &[f64],
    sigma: f64,
    options: &CmaOptions,
    stop: &StopCriteria,
    cancel: Option<&AtomicBool>,
) -> Minimum {
    let mut es = CmaEs::new(start, sigma, options);
    let reason = loop {
        if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            break StopReason::Cancelled;
        }
        let values = f(es.ask());
        es.tell(&values);
        if let Some(reason) = es.stop_reason(stop) {
            break reason;
        }
    };
    let (point, value) = es
        .best()
        .map_or((start.to_vec(), f64::INFINITY), |(p, v)| (p.to_vec(), v));
    Minimum {
        point,
        value,
        generations: es.generation(),
        evaluations: es.evaluations(),
        reason,
        shape: es.shape(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(f: impl Fn(&[f64]) -> f64) -> impl FnMut(&[Vec<f64>]) -> Vec<f64> {
        move |pop| pop.iter().map(|x| f(x)).collect()
    }

    fn ellipsoid(x: &[f64]) -> f64 {
        // Rotated, ill-conditioned (1e4) quadratic with its minimum at (1, 2, ..., 6).
        let n = x.len();
        (0..n)
            .map(|i| {
                let yi: f64 = (0..n)
                    .map(|j| (x[j] - (j + 1) as f64) * if (i + j) % 2 == 0 { 0.7 } else { 0.3 })
                    .sum();
                1e4f64.powf(i as f64 / (n - 1) as f64) * yi * yi
            })
            .sum()
    }

    #[test]
    fn solves_an_ill_conditioned_rotated_ellipsoid() {
        let stop = StopCriteria {
            max_generations: 2000,
            tol_x: 1e-9,
            tol_fun: 1e-14,
        };
        let m = minimize(
            batch(ellipsoid),
            &[0.0; 6],
            2.0,
            &CmaOptions::default(),
            &stop,
            None,
        );
        assert!(m.value < 1e-8, "{m:?}");
        assert!(m.reason != StopReason::MaxGenerations, "{m:?}");
    }

    #[test]
    fn a_warm_start_from_the_learned_shape_converges_sooner() {
        // Like frame-to-frame tracking: the same ill-conditioned (1e4) cost each time, the
        // start off by the same cost along every axis (far along the weak ones).
        let weight = |i: usize| 1e4f64.powf(i as f64 / 5.0);
        let cost = |x: &[f64]| -> f64 {
            x.iter()
                .enumerate()
                .map(|(i, v)| weight(i) * (v - 1.0).powi(2))
                .sum()
        };
        let start: Vec<f64> = (0..6).map(|i| 1.0 + 1.0 / weight(i).sqrt()).collect();
        let until = |target: f64, shape: Option<Vec<f64>>| {
            let mut es = CmaEs::new(
                &start,
                1.0,
                &CmaOptions {
                    shape,
                    ..CmaOptions::default()
                },
            );
            while es.best().is_none_or(|b| b.1 > target) && es.generation() < 2000 {
                let values: Vec<f64> = es.ask().iter().map(|x| cost(x)).collect();
                es.tell(&values);
            }
            es
        };
        let cold = until(1e-6, None);
        let trace: f64 = (0..6).map(|i| cold.shape()[i * 7]).sum();
        assert!((trace - 6.0).abs() < 1e-9, "{trace}");
        let warm = until(1e-6, Some(cold.shape()));
        assert!(
            2 * warm.generation() < cold.generation(),
            "warm {} against cold {} generations",
            warm.generation(),
            cold.generation()
        );
    }

    #[test]
    fn a_shape_that_is_not_a_covariance_is_the_identity() {
        for bad in [
            vec![1.0; 4],
            vec![1.0, 2.0, 0.0, 1.0],
            vec![f64::NAN; 4],
            vec![1.0; 3],
        ] {
            let es = CmaEs::new(
                &[0.0, 0.0],
                1.0,
                &CmaOptions {
                    shape: Some(bad.clone()),
                    ..CmaOptions::default()
                },
            );
            assert_eq!(es.shape(), vec![1.0, 0.0, 0.0, 1.0], "{bad:?}");
        }
    }

    #[test]
    fn same_seed_same_run_and_bounds_hold() {
        let opts = CmaOptions {
            seed: 7,
            lower: vec![-1.0; 6],
            upper: vec![0.5; 6],
            ..Default::default()
        };
        let stop = StopCriteria::default();
        let mut worst_violation = 0.0f64;
        let f = |pop: &[Vec<f64>]| -> Vec<f64> {
            pop.iter()
                .map(|x| x.iter().map(|v| (v - 3.0).powi(2)).sum())
                .collect()
        };
        let a = minimize(f, &[0.0; 6], 0.5, &opts, &stop, None);
        let b = minimize(
            |pop: &[Vec<f64>]| {
                for x in pop {
                    for v in x {
                        worst_violation = worst_violation.max(v - 0.5).max(-1.0 - v);
                    }
                }
                f(pop)
            },
            &[0.0; 6],
            0.5,
            &opts,
            &stop,
            None,
        );
        assert_eq!(a, b);
        assert!(worst_violation <= 0.0);
        assert!(a.point.iter().all(|v| (v - 0.5).abs() < 1e-2), "{a:?}");
    }

    #[test]
    fn cancel_stops_within_a_generation() {
        let cancel = AtomicBool::new(false);
        let mut calls = 0;
        let m = minimize(
            |pop: &[Vec<f64>]| {
                calls += 1;
                if calls == 3 {
                    cancel.store(true, Ordering::Relaxed);
                }
                pop.iter().map(|x| ellipsoid(x)).collect()
            },
            &[0.0; 6],
            1.0,
            &CmaOptions::default(),
            &StopCriteria::default(),
            Some(&cancel),
        );
        assert_eq!(m.reason, StopReason::Cancelled);
        assert_eq!(m.generations, 3);
    }
}
