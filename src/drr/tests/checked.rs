//! Tests of the checked renderer: a GPU that agrees is kept, one that renders wrongly or
//! fails falls back to the CPU.

use super::*;

/// A renderer that renders wrongly: the CPU's DRRs times `gain`, or a GPU error (also the
/// bench tests' known difference).
pub(super) struct WrongRenderer {
    pub(super) gain: Option<f32>,
}

impl DrrRenderer for WrongRenderer {
    fn description(&self) -> String {
        "wrong renderer".into()
    }

    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        let gain = self.gain.ok_or(DrrError::Gpu("device lost".into()))?;
        CpuRenderer::new().render_into(model, requests, out)?;
        out.values.iter_mut().for_each(|v| *v *= gain);
        Ok(())
    }
}

/// A checked `candidate` renders `requests` of the blob model; gives the DRRs and the reason
/// of the fallback, if any.
fn render_checked(candidate: Box<dyn DrrRenderer>) -> (DrrBatch, DrrBatch, Option<String>) {
    let mut rng = Rng(17);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 4);
    let checked = CheckedRenderer::new(candidate, Box::new(CpuRenderer::new()));
    let out = checked.render(&model, &requests).unwrap();
    let cpu = CpuRenderer::new().render(&model, &requests).unwrap();
    (out, cpu, checked.fallback_reason())
}

#[test]
fn a_checked_gpu_keeps_rendering_on_the_gpu() {
    if gpu().is_none() {
        return;
    }
    let candidate = Box::new(GpuRenderer::new(true).unwrap());
    let (out, cpu, fallback) = render_checked(candidate);
    assert_eq!(fallback, None);
    assert_eq!(out.offsets, cpu.offsets);
    let worst = out
        .values
        .iter()
        .zip(&cpu.values)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(worst < 1e-3 * max_abs(&cpu.values));
}

#[test]
fn a_renderer_that_renders_wrongly_falls_back_to_the_cpu() {
    let (out, cpu, fallback) = render_checked(Box::new(WrongRenderer { gain: Some(1.01) }));
    let reason = fallback.expect("a fallback");
    assert!(reason.contains("disagrees with the CPU"), "{reason}");
    assert_eq!(out, cpu);
    // An exact candidate is kept.
    let (_, _, fallback) = render_checked(Box::new(CpuRenderer::new()));
    assert_eq!(fallback, None);
}

#[test]
fn a_failing_gpu_falls_back_to_the_cpu() {
    let (out, cpu, fallback) = render_checked(Box::new(WrongRenderer { gain: None }));
    assert!(fallback.expect("a fallback").contains("device lost"));
    assert_eq!(out, cpu);
}
