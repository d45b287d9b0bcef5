//! What a renderer is built from once: the adapter, the device, the bind group layouts
//! and the two pipelines.

use super::AdapterSummary;
use super::{BATCH_BYTES, COLOR_FORMAT, DEPTH_FORMAT, GLOBALS_BYTES, RenderError, mesh};

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let ty = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Metal | wgpu::Backend::Dx12 => 1,
        _ => 2,
    };
    (ty, backend)
}

/// The adapter to render on: a real GPU first, then software. `WGPU_BACKEND` restricts the
/// backends; otherwise the primary backends (Vulkan, Metal, DX12) are searched first and GL
/// only when they offer nothing (probing GL looks for display servers, which a headless
/// machine does not have).
pub(super) fn pick_adapter() -> Result<wgpu::Adapter, RenderError> {
    let tries = match wgpu::Backends::from_env() {
        Some(b) => vec![b],
        None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL],
    };
    for backends in &tries {
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        descriptor.backends = *backends;
        let instance = wgpu::Instance::new(descriptor);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(*backends));
        adapters.sort_by_key(|a| rank(&a.get_info()));
        if let Some(a) = adapters.into_iter().next() {
            return Ok(a);
        }
    }
    let all = tries.iter().fold(wgpu::Backends::empty(), |a, b| a | *b);
    Err(RenderError::NoAdapter {
        backends: format!("{all:?}"),
        env: std::env::var("WGPU_BACKEND").unwrap_or_else(|_| "(unset)".into()),
    })
}

/// What a result reports about an adapter.
pub(super) fn summary(info: &wgpu::AdapterInfo) -> AdapterSummary {
    AdapterSummary {
        name: info.name.clone(),
        backend: info.backend.to_str().to_string(),
        device_type: format!("{:?}", info.device_type),
    }
}

/// The device and queue of `adapter`, and what to report about it.
pub(super) fn open_device(
    adapter: &wgpu::Adapter,
) -> Result<(AdapterSummary, wgpu::Device, wgpu::Queue), RenderError> {
    let summary = summary(&adapter.get_info());
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("dpl-sim renderer"),
        required_features: wgpu::Features::empty(),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| RenderError::Device {
        adapter: summary.name.clone(),
        message: e.to_string(),
    })?;
    Ok((summary, device, queue))
}

/// The bind group layouts: the scene pass's globals (one tile's uniforms at a dynamic
/// offset, the shadow maps' array, comparison sampler), the shadow pass's (uniforms only: it renders into the shadow map, so it must
/// not bind it), and the per-batch object uniforms.
pub(super) struct Layouts {
    pub(super) scene: wgpu::BindGroupLayout,
    pub(super) shadow: wgpu::BindGroupLayout,
    pub(super) objects: wgpu::BindGroupLayout,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device) -> Self {
        let globals_entry = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(GLOBALS_BYTES),
            },
            count: None,
        };
        let scene = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[
                globals_entry,
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let objects = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("objects"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(BATCH_BYTES),
                },
                count: None,
            }],
        });
        let shadow = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow globals"),
            entries: &[globals_entry],
        });
        Self {
            scene,
            shadow,
            objects,
        }
    }
}

/// The scene pipeline (Lambert shading with shadows, `msaa` samples) and the shadow
/// pipeline (depth only, biased). Both draw the same vertices.
pub(super) fn pipelines(
    device: &wgpu::Device,
    layouts: &Layouts,
    msaa: u32,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("scene shader"),
        source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
    });
    let layout = |label, globals: &wgpu::BindGroupLayout| {
        device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(globals), Some(&layouts.objects)],
            immediate_size: 0,
        })
    };
    let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Uint32];
    let buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<mesh::Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &vertex_attrs,
    })];
    let colour_targets = [Some(COLOR_FORMAT.into())];
    let pipeline = |label, layout: &wgpu::PipelineLayout, vertex_entry, fragment, bias, count| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some(vertex_entry),
                compilation_options: Default::default(),
                buffers: &buffers,
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias,
            }),
            multisample: wgpu::MultisampleState {
                count,
                ..Default::default()
            },
            fragment,
            multiview_mask: None,
            cache: None,
        })
    };
    let scene_fragment = wgpu::FragmentState {
        module: &shader,
        entry_point: Some("fs_main"),
        compilation_options: Default::default(),
        targets: &colour_targets,
    };
    let scene = pipeline(
        "scene",
        &layout("scene", &layouts.scene),
        "vs_main",
        Some(scene_fragment),
        wgpu::DepthBiasState::default(),
        msaa,
    );
    let shadow_bias = wgpu::DepthBiasState {
        constant: 2,
        slope_scale: 2.0,
        clamp: 0.0,
    };
    let shadow = pipeline(
        "shadow",
        &layout("shadow", &layouts.shadow),
        "vs_shadow",
        None,
        shadow_bias,
        1,
    );
    (scene, shadow)
}
