//! Zero-lag low-pass smoothing for export and plots: a 2nd-order Butterworth filter (bilinear
//! transform with the cutoff pre-warped) run forward then backward, so the phase cancels and
//! the magnitude response is squared (-6 dB at the cutoff). Ends are padded by odd reflection
//! and the filter starts in its steady state, so a trial's first and last frames neither
//! droop nor ring. Callers keep the raw series; these functions return new ones.

use super::KinematicsError;

/// Padding at each end, in multiples of the filter's time constant in samples (`fs / fc`),
/// capped by the series length: long enough for the start-up transient to die out.
const PAD_TIME_CONSTANTS: f64 = 3.0;

/// A 2nd-order low-pass Butterworth biquad, `a0 = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
    pad: usize,
}

impl Butterworth2 {
    /// The `what` of the [`KinematicsError::BadParameter`]s [`Butterworth2::low_pass`]
    /// returns: the sample rate, then the cutoff.
    pub const PARAMETERS: [&str; 2] = ["sample rate", "smoothing cutoff"];

    /// The low-pass with its -3 dB point at `cutoff_hz` for samples at `sample_rate_hz`;
    /// the cutoff must lie strictly between 0 and the Nyquist frequency.
    pub fn low_pass(cutoff_hz: f64, sample_rate_hz: f64) -> Result<Self, KinematicsError> {
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(KinematicsError::bad_parameter(
                Self::PARAMETERS[0],
                format!("must be positive, got {sample_rate_hz} Hz"),
            ));
        }
        if !(cutoff_hz > 0.0 && cutoff_hz < 0.5 * sample_rate_hz) {
            return Err(KinematicsError::bad_parameter(
                Self::PARAMETERS[1],
                format!(
                    "must lie between 0 and the Nyquist frequency {} Hz, got {cutoff_hz} Hz",
                    0.5 * sample_rate_hz
                ),
            ));
        }
        let k = (std::f64::consts::PI * cutoff_hz / sample_rate_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let b0 = k * k * norm;
        Ok(Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - sqrt2 * k + k * k) * norm],
            pad: (PAD_TIME_CONSTANTS * sample_rate_hz / cutoff_hz).ceil() as usize,
        })
    }

    /// One causal pass (transposed direct form II) over `x`, starting in the steady state of
    /// a constant input equal to `x[0]`.
    fn pass(&self, x: &mut [f64]) {
        let Some(&x0) = x.first() else {
            return;
        };
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        // Steady state for a constant input x0 (unit DC gain, so the output is x0 too).
        let mut z1 = x0 * (1.0 - b0);
        let mut z2 = x0 * (b2 - a2);
        for v in x.iter_mut() {
            let input = *v;
            let y = b0 * input + z1;
            z1 = b1 * input - a1 * y + z2;
            z2 = b2 * input - a2 * y;
            *v = y;
        }
    }

    /// The zero-lag (forward-backward) filtered copy of `x`.
    pub fn filtfilt(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = self.pad.min(n - 1);
        // Odd reflection about each end value keeps the slope continuous there.
        let mut buf = Vec::with_capacity(n + 2 * pad);
        buf.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        buf.extend_from_slice(x);
        buf.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        self.pass(&mut buf);
        buf.reverse();
        self.pass(&mut buf);
        buf.reverse();
        buf[pad..pad + n].to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(freq: f64, fs: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| 3.0 + 2.0 * (std::f64::consts::TAU * freq * i as f64 / fs).sin())
            .collect()
    }

    fn amplitude(x: &[f64]) -> f64 {
        let mid = &x[x.len() / 4..3 * x.len() / 4];
        let (lo, hi) = mid
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        (hi - lo) / 2.0
    }

    #[test]
    fn passes_below_and_stops_above_the_cutoff_without_lag() {
        let fs = 100.0;
        let f = Butterworth2::low_pass(5.0, fs).unwrap();
        // 1 Hz: |H|^2 = 1 / (1 + (1/5)^4) ~ 0.998 for the two passes.
        let low = sine(1.0, fs, 400);
        let out = f.filtfilt(&low);
        assert!((amplitude(&out) - 2.0).abs() < 0.02, "{}", amplitude(&out));
        // Zero lag: the filtered sine matches the input sample by sample.
        let worst = low
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "{worst}");
        // 20 Hz: |H|^2 = 1 / (1 + 4^4) ~ 0.004 (a Butterworth of order 2, applied twice).
        let high = sine(20.0, fs, 400);
        let out = f.filtfilt(&high);
        assert!(amplitude(&out) < 0.02, "{}", amplitude(&out));
        assert!((out[200] - 3.0).abs() < 0.02, "the mean passes");
        // At the cutoff the two passes give -6 dB: half the amplitude.
        let at = f.filtfilt(&sine(5.0, fs, 400));
        assert!((amplitude(&at) - 1.0).abs() < 0.05, "{}", amplitude(&at));
    }

    #[test]
    fn edges_follow_a_ramp_and_bad_cutoffs_are_refused() {
        let f = Butterworth2::low_pass(2.0, 12.5).unwrap();
        let ramp: Vec<f64> = (0..30).map(|i| 5.0 + 0.7 * i as f64).collect();
        let out = f.filtfilt(&ramp);
        // Odd reflection continues a ramp, so the ends do not droop (zero padding would pull
        // the first samples towards 0 by millimetres).
        let worst = ramp
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{worst}");
        assert_eq!(f.filtfilt(&[4.0]), vec![4.0]);
        assert!(Butterworth2::low_pass(6.25, 12.5).is_err());
        assert!(Butterworth2::low_pass(0.0, 12.5).is_err());
        assert!(Butterworth2::low_pass(1.0, f64::NAN).is_err());
    }
}
