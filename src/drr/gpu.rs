//! [`GpuRenderer`]: the DRR line integrals as a wgpu compute shader (`drr.wgsl` beside this
//! file), one dispatch per batch, reading back only the ROI pixels.
//!
//! Each bone's attenuation is uploaded once as an r32float 3D texture (kept in a small LRU
//! cache keyed by [`BoneModel::id`]) and sampled with `textureLoad` and a manual trilinear, so
//! it runs on every adapter, software ones (llvmpipe) included. Ray setup is done on the CPU in
//! f64 ([`RayGrid`]) and handed over in f32, 128 bytes per request; the box of the occupied
//! bricks goes with the batch's constants, and the shader samples only the slabs near it (the
//! others are exactly zero), bilinearly in each voxel plane. Batches larger than the
//! adapter's storage-buffer limit are split into several dispatches.

use std::sync::{Arc, Mutex, mpsc};

use lru::LruCache;
use wgpu::util::DeviceExt;

use super::{BoneModel, DrrBatch, DrrError, DrrRenderer, DrrRequest, RayGrid, validate};

/// How many bone volumes stay uploaded at once.
const VOLUME_CACHE: usize = 8;

/// Invocations per workgroup along x and y; must match `@workgroup_size` in `drr.wgsl`.
const WORKGROUP: u32 = 8;

/// One request as the shader reads it (`struct Request` in `drr.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuRequest {
    origin: [f32; 4],
    cam_a: [f32; 4],
    cam_b: [f32; 4],
    cam_0: [f32; 4],
    to_index: [[f32; 4]; 3],
    roi: [u32; 4],
}

/// The batch-wide constants (`struct Params` in `drr.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuParams {
    dims: [u32; 4],
    lo: [f32; 4],
    hi: [f32; 4],
}

/// A bone volume resident on the GPU.
struct Uploaded {
    view: wgpu::TextureView,
}

/// Buffers kept between calls, grown when a batch needs more.
struct Buffers {
    requests: wgpu::Buffer,
    output: wgpu::Buffer,
    staging: wgpu::Buffer,
}

/// Everything that changes from call to call, behind one lock (one batch at a time).
struct State {
    volumes: LruCache<u64, Uploaded>,
    buffers: Option<Buffers>,
}

/// The GPU backend on one wgpu adapter.
pub struct GpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    info: wgpu::AdapterInfo,
    /// Largest output of one dispatch (bytes): the storage-binding and buffer limits.
    max_output_bytes: u64,
    state: Mutex<State>,
}

impl std::fmt::Debug for GpuRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuRenderer")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .finish_non_exhaustive()
    }
}

/// Preference among adapter types, best first; software adapters come last.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The smallest output one dispatch must be able to hold (bytes): one 512 x 512 DRR.
const MIN_OUTPUT_BYTES: u64 = 4 * 512 * 512;

/// Checks that an adapter with `limits` and `downlevel` capabilities can run the DRR shader
/// (compute shaders, an 8 x 8 workgroup, its bindings, a useful output size); the error names
/// the first limit that falls short.
pub(crate) fn check_limits(
    limits: &wgpu::Limits,
    downlevel: &wgpu::DownlevelCapabilities,
) -> Result<(), String> {
    if !downlevel
        .flags
        .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
    {
        return Err("the adapter runs no compute shaders".into());
    }
    let l = limits;
    let needs: [(&str, u64, u64); 10] = [
        (
            "max_compute_workgroup_size_x",
            l.max_compute_workgroup_size_x.into(),
            WORKGROUP.into(),
        ),
        (
            "max_compute_workgroup_size_y",
            l.max_compute_workgroup_size_y.into(),
            WORKGROUP.into(),
        ),
        (
            "max_compute_invocations_per_workgroup",
            l.max_compute_invocations_per_workgroup.into(),
            (WORKGROUP * WORKGROUP).into(),
        ),
        (
            "max_compute_workgroups_per_dimension",
            l.max_compute_workgroups_per_dimension.into(),
            1,
        ),
        ("max_bind_groups", l.max_bind_groups.into(), 1),
        (
            "max_storage_buffers_per_shader_stage",
            l.max_storage_buffers_per_shader_stage.into(),
            2,
        ),
        (
            "max_sampled_textures_per_shader_stage",
            l.max_sampled_textures_per_shader_stage.into(),
            1,
        ),
        (
            "max_uniform_buffers_per_shader_stage",
            l.max_uniform_buffers_per_shader_stage.into(),
            1,
        ),
        (
            "max_storage_buffer_binding_size",
            l.max_storage_buffer_binding_size,
            MIN_OUTPUT_BYTES,
        ),
        ("max_buffer_size", l.max_buffer_size, MIN_OUTPUT_BYTES),
    ];
    match needs.iter().find(|(_, have, need)| have < need) {
        Some((name, have, need)) => Err(format!(
            "the adapter's {name} is {have}; the DRR shader needs at least {need}"
        )),
        None => Ok(()),
    }
}

impl GpuRenderer {
    /// Opens the best adapter wgpu finds (the `WGPU_BACKEND` environment variable narrows
    /// the backends). With `allow_software` false a CPU-type adapter (llvmpipe, WARP) is
    /// refused with [`DrrError::NoGpu`], which is what [`super::Backend::Auto`] wants.
    pub fn new(allow_software: bool) -> Result<Self, DrrError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let adapter = adapters
            .into_iter()
            .next()
            .ok_or_else(|| DrrError::NoGpu("wgpu found no adapter".into()))?;
        let info = adapter.get_info();
        if !allow_software && info.device_type == wgpu::DeviceType::Cpu {
            return Err(DrrError::NoGpu(format!(
                "only a software adapter ({}, {:?})",
                info.name, info.backend
            )));
        }
        check_limits(&adapter.limits(), &adapter.get_downlevel_capabilities())
            .map_err(|e| DrrError::NoGpu(format!("{}: {e}", info.name)))?;
        // The adapter's own limits: large bone volumes and batches need more than the
        // WebGPU defaults (2048 voxels per 3D texture side, 128 MiB per storage binding).
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("biplane drr"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| DrrError::Gpu(format!("opening {}: {e}", info.name)))?;
        // Errors of our own calls are caught by error scopes; anything else (device loss) is
        // reported instead of wgpu's default panic.
        device.on_uncaptured_error(Arc::new(|e: wgpu::Error| {
            eprintln!("biplane drr: uncaptured GPU error: {e}");
        }));
        // A shader or pipeline the adapter cannot build is an error, not a later crash.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("drr.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("drr.wgsl").into()),
        });
        let storage = |read_only| wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("drr layout"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D3,
                        multisampled: false,
                    },
                ),
                entry(1, storage(true)),
                entry(2, storage(false)),
                entry(
                    3,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("drr pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("drr pipeline"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(DrrError::Gpu(format!(
                "building the DRR shader on {}: {e}",
                info.name
            )));
        }
        let limits = device.limits();
        let max_output_bytes = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
            & !3;
        let cache_size =
            std::num::NonZeroUsize::new(VOLUME_CACHE).unwrap_or(std::num::NonZeroUsize::MIN);
        Ok(Self {
            device,
            queue,
            pipeline,
            layout,
            info,
            max_output_bytes,
            state: Mutex::new(State {
                volumes: LruCache::new(cache_size),
                buffers: None,
            }),
        })
    }

    /// The adapter's name and graphics API, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)".
    pub fn adapter_name(&self) -> String {
        format!("{} ({:?})", self.info.name, self.info.backend)
    }

    /// Uploads `model`'s volume as an r32float 3D texture.
    fn upload(&self, model: &BoneModel) -> Result<Uploaded, DrrError> {
        let v = model.volume();
        let max = self.device.limits().max_texture_dimension_3d as usize;
        if v.dims.iter().any(|&d| d > max) {
            return Err(DrrError::TooLarge(format!(
                "bone volume of {:?} voxels exceeds the GPU's 3D texture limit of {max} per side",
                v.dims
            )));
        }
        let size = wgpu::Extent3d {
            width: v.dims[0] as u32,
            height: v.dims[1] as u32,
            depth_or_array_layers: v.dims[2] as u32,
        };
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("bone attenuation"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(&v.data),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * size.width),
                rows_per_image: Some(size.height),
            },
            size,
        );
        Ok(Uploaded {
            view: texture.create_view(&wgpu::TextureViewDescriptor::default()),
        })
    }

    /// The buffers, replaced by larger ones when they cannot hold `request_bytes` of request
    /// records and `output_bytes` of output.
    fn buffers<'a>(
        &self,
        slot: &'a mut Option<Buffers>,
        request_bytes: u64,
        output_bytes: u64,
    ) -> &'a Buffers {
        let fits = slot
            .as_ref()
            .is_some_and(|b| b.requests.size() >= request_bytes && b.output.size() >= output_bytes);
        if !fits {
            // Free the old ones first: output and staging may be large.
            *slot = None;
        }
        slot.get_or_insert_with(|| {
            // Round up to a power of two (within the binding limit) so a slowly growing batch
            // does not reallocate on every call.
            let grow = |n: u64| {
                n.max(256)
                    .next_power_of_two()
                    .min(self.max_output_bytes)
                    .max(n)
            };
            let make = |label, size, usage| {
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage,
                    mapped_at_creation: false,
                })
            };
            use wgpu::BufferUsages as U;
            let output = grow(output_bytes);
            Buffers {
                requests: make(
                    "drr requests",
                    grow(request_bytes),
                    U::STORAGE | U::COPY_DST,
                ),
                output: make("drr output", output, U::STORAGE | U::COPY_SRC),
                staging: make("drr staging", output, U::MAP_READ | U::COPY_DST),
            }
        })
    }

    /// Splits the batch into runs of requests that fit one dispatch: at most
    /// `max_output_bytes` of output and 65535 requests (the dispatch z limit).
    fn chunks(&self, requests: &[DrrRequest]) -> Result<Vec<std::ops::Range<usize>>, DrrError> {
        let max_pixels = self.max_output_bytes / 4;
        let max_count = self.device.limits().max_compute_workgroups_per_dimension as usize;
        let mut chunks = Vec::new();
        let (mut start, mut pixels) = (0, 0u64);
        for (i, r) in requests.iter().enumerate() {
            let n = r.roi.pixel_count() as u64;
            if n > max_pixels {
                return Err(DrrError::TooLarge(format!(
                    "request {i}: {n} pixels exceed the GPU's {max_pixels} per dispatch"
                )));
            }
            let side = r.roi.width.max(r.roi.height).div_ceil(WORKGROUP) as usize;
            if side > max_count {
                return Err(DrrError::TooLarge(format!(
                    "request {i}: a {}x{} ROI needs {side} workgroups along one side, the GPU \
                     dispatches at most {max_count}",
                    r.roi.width, r.roi.height
                )));
            }
            if pixels + n > max_pixels || i - start == max_count {
                chunks.push(start..i);
                (start, pixels) = (i, 0);
            }
            pixels += n;
        }
        chunks.push(start..requests.len());
        Ok(chunks)
    }

    /// Renders with the state locked; errors of wgpu calls surface through the error scopes
    /// of [`DrrRenderer::render_into`].
    fn render_locked(
        &self,
        state: &mut State,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        let volume = state
            .volumes
            .try_get_or_insert(model.id(), || self.upload(model))?;
        let dims = model.volume().dims;
        // The box of the occupied bricks (empty, lo above hi, when none is occupied).
        let (lo, hi) = model
            .occupancy()
            .bounds()
            .map_or(([1.0f32; 3], [0.0f32; 3]), |(lo, hi)| {
                (lo.as_vec3().to_array(), hi.as_vec3().to_array())
            });
        let params = GpuParams {
            dims: [dims[0] as u32, dims[1] as u32, dims[2] as u32, 0],
            lo: [lo[0], lo[1], lo[2], 0.0],
            hi: [hi[0], hi[1], hi[2], 0.0],
        };
        let params = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("drr params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
        for chunk in self.chunks(requests)? {
            let base = out.offsets[chunk.start];
            let pixels = out.offsets[chunk.end] - base;
            if pixels == 0 {
                continue;
            }
            let records: Vec<GpuRequest> = requests[chunk.clone()]
                .iter()
                .zip(&out.offsets[chunk.clone()])
                .map(|(r, &offset)| gpu_request(model, r, (offset - base) as u32))
                .collect();
            let record_bytes: &[u8] = bytemuck::cast_slice(&records);
            let output_bytes = pixels as u64 * 4;
            let buffers = self.buffers(&mut state.buffers, record_bytes.len() as u64, output_bytes);
            self.queue.write_buffer(&buffers.requests, 0, record_bytes);
            let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("drr bind group"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&volume.view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: buffers.requests.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: buffers.output.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: params.as_entire_binding(),
                    },
                ],
            });
            let batch = &requests[chunk];
            let groups = |n: u32| n.div_ceil(WORKGROUP);
            let gx = batch.iter().map(|r| groups(r.roi.width)).max().unwrap_or(0);
            let gy = batch
                .iter()
                .map(|r| groups(r.roi.height))
                .max()
                .unwrap_or(0);
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("drr") });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("drr pass"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.dispatch_workgroups(gx, gy, batch.len() as u32);
            }
            encoder.copy_buffer_to_buffer(&buffers.output, 0, &buffers.staging, 0, output_bytes);
            self.queue.submit([encoder.finish()]);
            let slice = buffers.staging.slice(..output_bytes);
            let (tx, rx) = mpsc::channel();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                // The receiver waits below; a send can only fail if it is gone.
                let _ = tx.send(r);
            });
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| DrrError::Gpu(format!("waiting for the dispatch: {e}")))?;
            rx.recv()
                .map_err(|e| DrrError::Gpu(format!("read-back never completed: {e}")))?
                .map_err(|e| DrrError::Gpu(format!("mapping the read-back buffer: {e}")))?;
            {
                let view = slice
                    .get_mapped_range()
                    .map_err(|e| DrrError::Gpu(format!("reading back: {e}")))?;
                let values: &[f32] = bytemuck::try_cast_slice(&view)
                    .map_err(|e| DrrError::Gpu(format!("read-back layout: {e}")))?;
                out.values[base..base + pixels].copy_from_slice(values);
            }
            buffers.staging.unmap();
        }
        Ok(())
    }
}

/// The shader's record of `request`, its output starting at `offset` in the dispatch's buffer.
fn gpu_request(model: &BoneModel, request: &DrrRequest, offset: u32) -> GpuRequest {
    let g = RayGrid::new(model, request);
    let v4 = |v: glam::DVec3| v.as_vec3().extend(0.0).to_array();
    GpuRequest {
        origin: v4(g.origin),
        cam_a: v4(g.cam_a),
        cam_b: v4(g.cam_b),
        cam_0: v4(g.cam_0),
        to_index: [
            v4(g.to_index.x_axis),
            v4(g.to_index.y_axis),
            v4(g.to_index.z_axis),
        ],
        roi: [request.roi.width, request.roi.height, offset, 0],
    }
}

impl DrrRenderer for GpuRenderer {
    fn description(&self) -> String {
        format!("gpu: {}", self.adapter_name())
    }

    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        validate(requests)?;
        out.reset_for(requests);
        if out.values.is_empty() {
            return Ok(());
        }
        let mut guard = self
            .state
            .lock()
            .map_err(|_| DrrError::Gpu("an earlier render panicked".into()))?;
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let result = self.render_locked(&mut guard, model, requests, out);
        // Scopes pop innermost first.
        let memory = pollster::block_on(memory.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = memory.or(validation) {
            // A failed upload must not stay cached.
            guard.volumes.pop(&model.id());
            return Err(DrrError::Gpu(e.to_string()));
        }
        result
    }
}
