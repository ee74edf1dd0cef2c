//! The GPU backend's stand-in in a build without the `gpu` feature: [`GpuRenderer::new`]
//! always refuses, so `--backend gpu`, the automatic choice and `bench drr` say that this
//! build has no GPU renderer.

use super::{BoneModel, DrrBatch, DrrError, DrrRenderer, DrrRequest};

/// The GPU backend, absent from this build: no value of it can exist.
#[derive(Debug)]
pub struct GpuRenderer {
    never: std::convert::Infallible,
}

impl GpuRenderer {
    /// Refuses: this build has no GPU renderer.
    pub fn new(_allow_software: bool) -> Result<Self, DrrError> {
        Err(DrrError::NoGpu(
            "this biplane was built without the GPU renderer (feature `gpu`); rebuild it with \
             `cargo build --release` (default features)"
                .into(),
        ))
    }

    /// The adapter's name (there is none: no value of this type exists).
    pub fn adapter_name(&self) -> String {
        match self.never {}
    }
}

impl DrrRenderer for GpuRenderer {
    fn description(&self) -> String {
        match self.never {}
    }

    fn render_into(
        &self,
        _model: &BoneModel,
        _requests: &[DrrRequest],
        _out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        match self.never {}
    }
}
