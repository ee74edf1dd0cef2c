//! Statistics of error series and of the repeatability between two trials: mean absolute
//! error, standard deviation and RMSE ([`ErrorStats`]), Student t quantiles and tail
//! probabilities (from `statrs`, whose regularised incomplete beta function is tested against
//! the same tables), and the two one-sided tests (TOST, Schuirmann 1987) for the equivalence
//! of two means within a margin, paired or unpaired (Welch), with the 95% confidence
//! interval of the difference and the `1 - 2 alpha` interval the TOST decision rests on.
//! Units are those of the data (degrees or millimetres in this crate).

use serde::Serialize;
use statrs::distribution::{Continuous, ContinuousCDF, Normal, StudentsT};

/// Mean absolute error, its standard deviation and the root-mean-square error of a series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Mean of |e|.
    pub mae: f64,
    /// Standard deviation of |e| (n - 1).
    pub sd: f64,
    /// sqrt(mean(e^2)).
    pub rmse: f64,
}

impl ErrorStats {
    /// Statistics of `errors` (signed or not: MAE and SD use |e|). An empty series gives
    /// zeros, a single value an SD of 0.
    pub fn of(errors: &[f64]) -> Self {
        let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
        Self {
            mae: mean(&abs),
            sd: sample_sd(&abs),
            rmse: mean(&errors.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
        }
    }
}

/// Arithmetic mean (0 for an empty series).
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// Sample variance with the n - 1 denominator (0 for fewer than two values).
pub fn sample_variance(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let m = mean(values);
    values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64
}

/// Sample standard deviation with the n - 1 denominator (0 for fewer than two values).
pub fn sample_sd(values: &[f64]) -> f64 {
    sample_variance(values).sqrt()
}

/// Above this many degrees of freedom Student's t is taken as the standard normal: their
/// quantiles differ by less than 3e-6 there (`(z^3 + z) / (4 df)`), while statrs's
/// incomplete beta function loses digits (1e-6 off at 1e9) and its inverse may not return
/// (seen at 1e8).
const NORMAL_DF: f64 = 1e6;

/// Student's t with `df` degrees of freedom, or the standard normal above [`NORMAL_DF`];
/// `None` unless `df > 0` (infinity allowed).
enum Distribution {
    Student(StudentsT),
    Normal(Normal),
}

impl Distribution {
    fn new(df: f64) -> Option<Self> {
        if df.is_nan() || df <= 0.0 {
            return None;
        }
        Some(if df > NORMAL_DF {
            Self::Normal(Normal::standard())
        } else {
            Self::Student(StudentsT::new(0.0, 1.0, df).ok()?)
        })
    }

    fn sf(&self, x: f64) -> f64 {
        match self {
            Self::Student(t) => t.sf(x),
            Self::Normal(n) => n.sf(x),
        }
    }

    fn inverse_cdf(&self, p: f64) -> f64 {
        let t = match self {
            Self::Student(t) => t,
            Self::Normal(n) => return n.inverse_cdf(p),
        };
        // statrs inverts the incomplete beta function, which loses digits at large df (7e-6
        // off at df = 1e5, 1e-4 at 1e6); Newton steps on its accurate distribution function
        // restore them. The residual F(q) - p comes from the tail nearer p, to keep precision.
        let mut q = t.inverse_cdf(p);
        for _ in 0..3 {
            let residual = if p > 0.5 {
                (1.0 - p) - t.sf(q)
            } else {
                t.cdf(q) - p
            };
            let density = t.pdf(q);
            if !(density > 0.0 && residual.is_finite()) {
                break;
            }
            q -= residual / density;
        }
        q
    }
}

/// The `p` quantile of Student's t with `df` degrees of freedom (e.g. `t_quantile(0.975,
/// 10)` = 2.228); `None` unless `0 < p < 1` and `df > 0`.
pub fn t_quantile(p: f64, df: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) {
        return None;
    }
    Some(Distribution::new(df)?.inverse_cdf(p))
}

/// The upper tail `P(T > t)` of Student's t with `df` degrees of freedom; `None` unless
/// `df > 0` and `t` is not NaN.
pub fn t_upper_tail(t: f64, df: f64) -> Option<f64> {
    if t.is_nan() {
        return None;
    }
    Some(Distribution::new(df)?.sf(t))
}

/// How the two samples of a TOST relate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TostDesign {
    /// The same units measured twice: the test is on the per-unit differences (df = n - 1).
    Paired,
    /// Independent samples, unequal variances: Welch's standard error and
    /// Welch-Satterthwaite degrees of freedom.
    Welch,
}

/// The two one-sided tests for `-margin < mean(x) - mean(y) < margin`.
///
/// Lower test: H0 `d <= -margin`, `t_lower = (d + margin) / se`, p = P(T > t_lower); upper
/// test: H0 `d >= margin`, `t_upper = (d - margin) / se`, p = P(T < t_upper). Equivalence
/// is concluded at level `alpha` when both are rejected, i.e. when the `1 - 2 alpha`
/// confidence interval lies inside the margin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tost {
    /// Paired or Welch.
    pub design: TostDesign,
    /// The estimated difference `mean(x) - mean(y)` (for paired data the mean of `x - y`).
    pub difference: f64,
    /// Its standard error.
    pub standard_error: f64,
    /// Degrees of freedom (fractional for Welch).
    pub df: f64,
    /// The equivalence margin: the bounds are `-margin` and `+margin`.
    pub margin: f64,
    /// Level of each one-sided test (0.05 gives a 90% interval).
    pub alpha: f64,
    /// t statistic of the lower test.
    pub t_lower: f64,
    /// p-value of the lower test.
    pub p_lower: f64,
    /// t statistic of the upper test.
    pub t_upper: f64,
    /// p-value of the upper test.
    pub p_upper: f64,
    /// The TOST p-value: the larger of the two.
    pub p: f64,
    /// The 95% confidence interval of the difference.
    pub ci95: [f64; 2],
    /// The `1 - 2 alpha` confidence interval (90% at alpha 0.05) used by the TOST decision.
    pub ci_tost: [f64; 2],
    /// Whether equivalence is concluded (`p < alpha`).
    pub equivalent: bool,
}

/// TOST from a difference, its standard error and degrees of freedom. `None` when `se` is
/// not positive and finite, `df` is not positive, `margin` is not positive or `alpha` is not
/// inside (0, 0.5).
pub fn tost_from_summary(
    design: TostDesign,
    difference: f64,
    standard_error: f64,
    df: f64,
    margin: f64,
    alpha: f64,
) -> Option<Tost> {
    let se = standard_error;
    if !(se.is_finite()
        && se > 0.0
        && margin > 0.0
        && alpha > 0.0
        && alpha < 0.5
        && difference.is_finite())
    {
        return None;
    }
    let t_lower = (difference + margin) / se;
    let t_upper = (difference - margin) / se;
    let p_lower = t_upper_tail(t_lower, df)?;
    // P(T < t_upper) = P(T > -t_upper) by symmetry.
    let p_upper = t_upper_tail(-t_upper, df)?;
    let interval = |level: f64| -> Option<[f64; 2]> {
        let half = t_quantile(1.0 - (1.0 - level) / 2.0, df)? * se;
        Some([difference - half, difference + half])
    };
    let p = p_lower.max(p_upper);
    Some(Tost {
        design,
        difference,
        standard_error: se,
        df,
        margin,
        alpha,
        t_lower,
        p_lower,
        t_upper,
        p_upper,
        p,
        ci95: interval(0.95)?,
        ci_tost: interval(1.0 - 2.0 * alpha)?,
        equivalent: p < alpha,
    })
}

/// Paired TOST of `x` against `y` (same length, at least two pairs, not all differences
/// equal); `None` otherwise.
pub fn tost_paired(x: &[f64], y: &[f64], margin: f64, alpha: f64) -> Option<Tost> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let d: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    let n = d.len() as f64;
    tost_from_summary(
        TostDesign::Paired,
        mean(&d),
        sample_sd(&d) / n.sqrt(),
        n - 1.0,
        margin,
        alpha,
    )
}

/// Unpaired (Welch) TOST of `x` against `y` (at least two values each, not both constant);
/// `None` otherwise.
pub fn tost_welch(x: &[f64], y: &[f64], margin: f64, alpha: f64) -> Option<Tost> {
    if x.len() < 2 || y.len() < 2 {
        return None;
    }
    let (nx, ny) = (x.len() as f64, y.len() as f64);
    let (vx, vy) = (sample_variance(x) / nx, sample_variance(y) / ny);
    let df = (vx + vy).powi(2) / (vx * vx / (nx - 1.0) + vy * vy / (ny - 1.0));
    tost_from_summary(
        TostDesign::Welch,
        mean(x) - mean(y),
        (vx + vy).sqrt(),
        df,
        margin,
        alpha,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn stats_of_a_known_series() {
        let s = ErrorStats::of(&[1.0, -3.0, 2.0]);
        assert!((s.mae - 2.0).abs() < 1e-12);
        assert!((s.sd - 1.0).abs() < 1e-12);
        assert!((s.rmse - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(ErrorStats::of(&[]).mae, 0.0);
        assert_eq!(ErrorStats::of(&[-2.0]).sd, 0.0);
    }

    /// Two-sided critical values of Student's t as printed in the usual tables (e.g. Fisher
    /// and Yates; NIST/SEMATECH e-Handbook of Statistical Methods, section 1.3.6.7.2), to
    /// the six digits given by R's `qt`.
    #[test]
    fn t_quantiles_match_the_tables() {
        for (p, df, t) in [
            (0.975, 1.0, 12.706205),
            (0.975, 10.0, 2.228139),
            (0.95, 5.0, 2.015048),
            (0.995, 20.0, 2.845340),
            (0.975, 30.0, 2.042272),
            (0.95, 120.0, 1.657651),
        ] {
            let q = t_quantile(p, df).unwrap();
            assert!(close(q, t, 2e-6), "t({p}, {df}) = {q}, table {t}");
            assert!(close(t_quantile(1.0 - p, df).unwrap(), -t, 2e-6));
            assert!(close(t_upper_tail(t, df).unwrap(), 1.0 - p, 1e-7));
        }
        // Large df (Welch's can be large): qt(0.975, 1000) and qt(0.975, 1e5) of R, then
        // the normal limit; statrs alone is 7e-6 off at 1e5 and does not return at 1e8.
        for (df, t) in [
            (1e3, 1.962339),
            (1e5, 1.959988),
            (1e7, 1.959964),
            (1e9, 1.959964),
            (f64::INFINITY, 1.959964),
        ] {
            let q = t_quantile(0.975, df).unwrap();
            assert!(close(q, t, 2e-6), "df {df}: {q}");
        }
        assert_eq!(t_quantile(1.0, 5.0), None);
        assert_eq!(t_quantile(0.5, 0.0), None);
        assert_eq!(t_upper_tail(f64::NAN, 3.0), None);
        assert_eq!(t_upper_tail(1.0, f64::NAN), None);
    }

    /// NCSS Statistical Software documentation, two-sample t-test for equivalence, yields of
    /// two groups (13 and 16 values), margin +-110, alpha 0.025; the figures as reproduced
    /// in the TOSTER R package's tests (`tests/testthat/test-NCSS1.R`, Welch variant).
    #[test]
    fn welch_tost_reproduces_the_ncss_example() {
        let a = [
            452.0, 874.0, 554.0, 447.0, 356.0, 754.0, 558.0, 574.0, 664.0, 682.0, 547.0, 435.0,
            245.0,
        ];
        let b = [
            546.0, 547.0, 774.0, 465.0, 459.0, 665.0, 467.0, 365.0, 589.0, 534.0, 456.0, 651.0,
            654.0, 665.0, 546.0, 537.0,
        ];
        let t = tost_welch(&a, &b, 110.0, 0.025).unwrap();
        assert_eq!(t.design, TostDesign::Welch);
        assert!(close(t.difference, -8.1153846, 1e-6), "{t:?}");
        assert!(close(t.standard_error, 53.618547, 1e-5), "{t:?}");
        assert!(close(t.df, 19.169, 5e-4), "{t:?}");
        // At alpha 0.025 the TOST interval is the 95% one.
        assert!(close(t.ci_tost[0], -120.27336, 1e-4), "{t:?}");
        assert!(close(t.ci_tost[1], 104.04259, 1e-4), "{t:?}");
        assert_eq!(t.ci95, t.ci_tost);
        assert!(close(t.p_lower, 0.03628, 5e-6), "{t:?}");
        assert!(close(t.p_upper, 0.02002, 5e-6), "{t:?}");
        assert_eq!(t.p, t.p_lower);
        assert!(!t.equivalent, "p 0.036 > alpha 0.025");
        assert!(tost_welch(&a, &b, 110.0, 0.05).unwrap().equivalent);
    }

    /// Lakens (2017), Soc Psychol Personal Sci 8:355, the paired example: n = 65 pairs,
    /// means 5.83 and 5.75, SDs 1.17 and 1.30, correlation 0.745, raw bounds +-0.34,
    /// alpha 0.05; figures from the TOSTER R package (`TOSTpaired.raw`, its
    /// `tests/testthat/test-known_results.R`).
    #[test]
    fn paired_tost_reproduces_lakens_2017() {
        let (n, sd1, sd2, r) = (65.0f64, 1.17f64, 1.30f64, 0.745f64);
        let sd_diff = (sd1 * sd1 + sd2 * sd2 - 2.0 * r * sd1 * sd2).sqrt();
        let t = tost_from_summary(
            TostDesign::Paired,
            5.83 - 5.75,
            sd_diff / n.sqrt(),
            n - 1.0,
            0.34,
            0.05,
        )
        .unwrap();
        assert!(close(t.t_lower, 3.803437, 1e-5), "{t:?}");
        assert!(close(t.p_lower, 0.0001606103, 1e-9), "{t:?}");
        assert!(close(t.t_upper, -2.354508, 1e-5), "{t:?}");
        assert!(close(t.p_upper, 0.01081349, 1e-8), "{t:?}");
        assert!(close(t.ci_tost[0], -0.1043032, 1e-6), "{t:?}");
        assert!(close(t.ci_tost[1], 0.2643032, 1e-6), "{t:?}");
        assert!(close(t.ci95[0], -0.1406022, 1e-6), "{t:?}");
        assert!(close(t.ci95[1], 0.3006022, 1e-6), "{t:?}");
        assert!(t.equivalent);
    }

    #[test]
    fn paired_tost_is_the_one_sample_test_of_the_differences() {
        // Differences 0.1, 0.3, -0.1, 0.1: mean 0.1, SD sqrt(0.08/3), df 3.
        let x = [1.1, 2.3, 2.9, 4.1];
        let y = [1.0, 2.0, 3.0, 4.0];
        let t = tost_paired(&x, &y, 0.5, 0.05).unwrap();
        let se = (0.08f64 / 3.0).sqrt() / 2.0;
        assert!(close(t.difference, 0.1, 1e-12));
        assert!(close(t.standard_error, se, 1e-12));
        assert_eq!(t.df, 3.0);
        assert!(close(t.t_upper, (0.1 - 0.5) / se, 1e-9));
        let half = 2.353363 * se; // t(0.95, 3)
        assert!(close(t.ci_tost[1], 0.1 + half, 1e-6), "{t:?}");
        assert!(t.equivalent);
        assert!(tost_paired(&x, &y[..3], 0.5, 0.05).is_none());
        assert!(tost_paired(&y, &y, 0.5, 0.05).is_none(), "zero spread");
        assert!(tost_welch(&x, &y, 0.0, 0.05).is_none(), "no margin");
    }
}
