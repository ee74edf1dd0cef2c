//! [`CheckedRenderer`]: a GPU renderer that must agree with the CPU renderer before its DRRs
//! are used. The first DRRs of each bone are rendered on both ([`compare_renderers`]); when
//! they differ beyond [`AGREEMENT_TOLERANCE`], or the GPU fails, the renderer says so once
//! on stderr and renders on the CPU from then on. A GPU that renders wrongly would otherwise
//! give wrong poses without a sign.

use std::collections::HashSet;
use std::sync::Mutex;

use super::{BoneModel, DrrBatch, DrrError, DrrRenderer, DrrRequest};

/// The largest relative difference ([`Agreement::relative`]) accepted between the GPU and CPU
/// DRRs (llvmpipe agrees to about 1e-5).
pub const AGREEMENT_TOLERANCE: f64 = 1e-3;

/// How many requests of a bone's first batch are compared.
pub const CHECKED_REQUESTS: usize = 4;

/// How two renderers' DRRs of the same requests compare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// Largest absolute difference of a pixel.
    pub max_abs_diff: f64,
    /// Largest absolute value of the reference's pixels.
    pub peak: f64,
}

impl Agreement {
    /// `max_abs_diff / peak` (infinite for a difference over an all-zero reference, zero when
    /// both are zero).
    pub fn relative(&self) -> f64 {
        if self.max_abs_diff == 0.0 {
            0.0
        } else {
            self.max_abs_diff / self.peak
        }
    }

    /// Whether the comparison says anything: the reference has a non-zero pixel.
    pub fn is_conclusive(&self) -> bool {
        self.peak > 0.0
    }
}

/// Renders `requests` of `model` on `candidate` and `reference` and compares the pixels
/// (a non-finite candidate pixel counts as an infinite difference).
pub fn compare_renderers(
    candidate: &dyn DrrRenderer,
    reference: &dyn DrrRenderer,
    model: &BoneModel,
    requests: &[DrrRequest],
) -> Result<Agreement, DrrError> {
    let a = candidate.render(model, requests)?;
    let b = reference.render(model, requests)?;
    let mut agreement = Agreement {
        max_abs_diff: 0.0,
        peak: 0.0,
    };
    for (&x, &y) in a.values.iter().zip(&b.values) {
        let diff = (f64::from(x) - f64::from(y)).abs();
        agreement.max_abs_diff =
            agreement
                .max_abs_diff
                .max(if diff.is_nan() { f64::INFINITY } else { diff });
        agreement.peak = agreement.peak.max(f64::from(y).abs());
    }
    Ok(agreement)
}

/// What the renderer knows so far.
#[derive(Default)]
struct CheckState {
    /// Bones ([`BoneModel::id`]) whose DRRs agreed.
    checked: HashSet<u64>,
    /// Why the candidate is no longer used, once it is not.
    fallback: Option<String>,
}

/// A candidate renderer (the GPU) checked against a reference (the CPU) on each bone's first
/// DRRs, and replaced by the reference for good when it disagrees or fails.
pub struct CheckedRenderer {
    candidate: Box<dyn DrrRenderer>,
    reference: Box<dyn DrrRenderer>,
    tolerance: f64,
    state: Mutex<CheckState>,
}

impl CheckedRenderer {
    /// `candidate` checked against `reference` with [`AGREEMENT_TOLERANCE`].
    pub fn new(candidate: Box<dyn DrrRenderer>, reference: Box<dyn DrrRenderer>) -> Self {
        Self {
            candidate,
            reference,
            tolerance: AGREEMENT_TOLERANCE,
            state: Mutex::new(CheckState::default()),
        }
    }

    /// Why the reference renders instead of the candidate, once it does.
    pub fn fallback_reason(&self) -> Option<String> {
        self.lock().fallback.clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, CheckState> {
        // The state stays consistent even if a holder panicked: it is two plain fields.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Switches to the reference for good, saying why on stderr (once).
    fn fall_back(&self, reason: String) {
        let mut state = self.lock();
        if state.fallback.is_none() {
            eprintln!(
                "warning: {reason}; the DRRs are rendered by {} instead",
                self.reference.description()
            );
            state.fallback = Some(reason);
        }
    }

    /// Compares the renderers on the first requests of `model` unless that bone is checked;
    /// a disagreement or a candidate error makes [`Self::fall_back`].
    fn check(&self, model: &BoneModel, requests: &[DrrRequest]) -> Result<(), DrrError> {
        if self.lock().checked.contains(&model.id()) {
            return Ok(());
        }
        let sample = &requests[..requests.len().min(CHECKED_REQUESTS)];
        let name = self.candidate.description();
        match compare_renderers(
            self.candidate.as_ref(),
            self.reference.as_ref(),
            model,
            sample,
        ) {
            Ok(a) if a.relative() > self.tolerance => self.fall_back(format!(
                "{name} disagrees with the CPU renderer: DRR pixels differ by {:.2e} of the \
                 peak (tolerance {:.0e})",
                a.relative(),
                self.tolerance
            )),
            Ok(a) if a.is_conclusive() => {
                self.lock().checked.insert(model.id());
            }
            Ok(_) => {}
            Err(e @ DrrError::BadRequest { .. }) => return Err(e),
            Err(e) => self.fall_back(format!("{name} failed: {e}")),
        }
        Ok(())
    }
}

impl DrrRenderer for CheckedRenderer {
    fn description(&self) -> String {
        match self.fallback_reason() {
            Some(_) => format!("{} (GPU check failed)", self.reference.description()),
            None => format!("{} (checked against the CPU)", self.candidate.description()),
        }
    }

    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        if self.fallback_reason().is_none() {
            self.check(model, requests)?;
        }
        if self.fallback_reason().is_some() {
            return self.reference.render_into(model, requests, out);
        }
        match self.candidate.render_into(model, requests, out) {
            Err(e @ (DrrError::Gpu(_) | DrrError::TooLarge(_))) => {
                self.fall_back(format!("{} failed: {e}", self.candidate.description()));
                self.reference.render_into(model, requests, out)
            }
            other => other,
        }
    }
}
