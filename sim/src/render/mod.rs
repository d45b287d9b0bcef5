//! Off-screen rendering of a [`World`] with wgpu: render to texture, copy to a buffer,
//! read back. No window and no display server; on a machine without a GPU it runs on
//! Mesa's software rasterizers (Vulkan lavapipe or GL llvmpipe through EGL surfaceless).
//!
//! One [`Renderer`] is reused for a whole episode: pipelines, meshes, targets and the
//! readback buffer are created once (targets again only when the image size changes).

mod camera;
mod mesh;
mod output;

pub use camera::{Camera, MAX_SIZE};
pub use output::{Frame, save_gif, save_png};

use crate::World;
use crate::visual::{Material, Pattern};
use bytemuck::{Pod, Zeroable};
use rapier3d::glamx::glam::camera::rh::{proj::directx::orthographic, view::look_at_mat4};
use rapier3d::glamx::{Mat4, Vec3};
use rapier3d::prelude::{Pose, SharedShape};
use std::collections::HashMap;
use thiserror::Error;

/// Errors of rendering.
#[derive(Debug, Error)]
pub enum RenderError {
    /// No graphics adapter was found.
    #[error(
        "no graphics adapter found for backends {backends} (WGPU_BACKEND={env}). On a machine \
         without a GPU install Mesa's software drivers: `apt-get install mesa-vulkan-drivers` \
         (Vulkan, lavapipe) or `apt-get install libegl-mesa0 libgl1-mesa-dri` (GL, llvmpipe)"
    )]
    NoAdapter {
        /// Backends searched.
        backends: String,
        /// The value of WGPU_BACKEND.
        env: String,
    },
    /// The adapter refused to create a device.
    #[error("the graphics adapter `{adapter}` could not create a device: {message}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// wgpu's message.
        message: String,
    },
    /// An image size out of range.
    #[error("image {what} {value} is invalid: it must be between 1 and {max} pixels")]
    BadSize {
        /// `width` or `height`.
        what: &'static str,
        /// The value.
        value: u32,
        /// The limit.
        max: u32,
    },
    /// A camera that defines no view.
    #[error("invalid camera: {0}")]
    BadCamera(String),
    /// Reading the frame back failed.
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
    /// Writing an image file failed.
    #[error("cannot write image {path}: {message}")]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        message: String,
    },
}

/// Renderer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RendererConfig {
    /// Multisample count (1 or 4).
    pub msaa: u32,
    /// Side of the square shadow map (texels).
    pub shadow_map_size: u32,
    /// Direction the light travels (need not be normalised).
    pub light_dir: [f32; 3],
    /// Ambient fraction of the light, 0 … 1.
    pub ambient: f32,
    /// Background colour (linear RGB).
    pub background: [f64; 3],
    /// Centre of the region the shadow map covers (m).
    pub shadow_center: [f32; 3],
    /// Half extent of the region the shadow map covers (m).
    pub shadow_extent: f32,
}

impl Default for RendererConfig {
    fn default() -> Self {
        Self {
            msaa: 4,
            shadow_map_size: 256,
            light_dir: [0.25, 0.55, -0.8],
            ambient: 0.35,
            background: [0.78, 0.82, 0.88],
            shadow_center: [0.35, 0.0, 0.2],
            shadow_extent: 0.9,
        }
    }
}

/// Which adapter a renderer runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterSummary {
    /// Adapter name (e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`).
    pub name: String,
    /// Backend (`vulkan`, `gl`, …).
    pub backend: String,
    /// Device type (`Cpu`, `DiscreteGpu`, …).
    pub device_type: String,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    light_dir: [f32; 4],
    shadow: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Object {
    model: [[f32; 4]; 4],
    color: [f32; 4],
    pattern: [f32; 4],
}

/// Objects per draw call (the shader's `BATCH`).
const BATCH: usize = 128;
/// Bytes of one batch of objects in the uniform buffer.
const BATCH_BYTES: u64 = (BATCH * std::mem::size_of::<Object>()) as u64;

/// A shape's flat-shaded triangles, kept with the shape so its address (the cache key) is
/// never reused while cached.
struct CpuMesh {
    _shape: SharedShape,
    vertices: Vec<mesh::Vertex>,
}

/// The static vertex buffer of all drawn objects, rebuilt only when the set of drawn
/// shapes changes.
struct Geometry {
    shapes: Vec<usize>,
    vertices: wgpu::Buffer,
    batches: Vec<std::ops::Range<u32>>,
}

struct Targets {
    width: u32,
    height: u32,
    color: wgpu::TextureView,
    resolve: Option<wgpu::TextureView>,
    resolve_texture: wgpu::Texture,
    depth: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

/// An off-screen renderer.
pub struct Renderer {
    config: RendererConfig,
    adapter: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    scene_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    shadow_bind_group: wgpu::BindGroup,
    shadow_view: wgpu::TextureView,
    objects_layout: wgpu::BindGroupLayout,
    objects: wgpu::Buffer,
    objects_group: wgpu::BindGroup,
    object_batches: usize,
    meshes: HashMap<usize, CpuMesh>,
    geometry: Option<Geometry>,
    targets: Option<Targets>,
    scratch: Vec<Object>,
    keys: Vec<usize>,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter)
            .field("config", &self.config)
            .field("meshes", &self.meshes.len())
            .finish()
    }
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

fn draw_batches(pass: &mut wgpu::RenderPass<'_>, geometry: &Geometry, objects: &wgpu::BindGroup) {
    pass.set_vertex_buffer(0, geometry.vertices.slice(..));
    for (k, range) in geometry.batches.iter().enumerate() {
        if range.is_empty() {
            continue;
        }
        pass.set_bind_group(1, objects, &[(k as u64 * BATCH_BYTES) as u32]);
        pass.draw(range.clone(), 0..1);
    }
}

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
fn pick_adapter() -> Result<wgpu::Adapter, RenderError> {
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

/// The device and queue of `adapter`, and what to report about it.
fn open_device(
    adapter: &wgpu::Adapter,
) -> Result<(AdapterSummary, wgpu::Device, wgpu::Queue), RenderError> {
    let info = adapter.get_info();
    let summary = AdapterSummary {
        name: info.name.clone(),
        backend: info.backend.to_str().to_string(),
        device_type: format!("{:?}", info.device_type),
    };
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

/// The bind group layouts: the scene pass's globals (uniforms, shadow map, comparison
/// sampler), the shadow pass's (uniforms only: it renders into the shadow map, so it must
/// not bind it), and the per-batch object uniforms.
struct Layouts {
    scene: wgpu::BindGroupLayout,
    shadow: wgpu::BindGroupLayout,
    objects: wgpu::BindGroupLayout,
}

impl Layouts {
    fn new(device: &wgpu::Device) -> Self {
        let globals_entry = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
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
                        view_dimension: wgpu::TextureViewDimension::D2,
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
fn pipelines(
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

/// The uniforms both passes read, the shadow map, and the two bind groups over them.
struct GlobalBindings {
    buffer: wgpu::Buffer,
    shadow_view: wgpu::TextureView,
    scene_group: wgpu::BindGroup,
    shadow_group: wgpu::BindGroup,
}

impl GlobalBindings {
    fn new(device: &wgpu::Device, layouts: &Layouts, shadow_map_size: u32) -> Self {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadow_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d {
                width: shadow_map_size,
                height: shadow_map_size,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let shadow_view = shadow_texture.create_view(&Default::default());
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layouts.scene,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&shadow_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let shadow_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow globals"),
            layout: &layouts.shadow,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: buffer.as_entire_binding(),
            }],
        });
        Self {
            buffer,
            shadow_view,
            scene_group,
            shadow_group,
        }
    }
}

impl Renderer {
    /// Picks an adapter (a real GPU first, then software; `WGPU_BACKEND` restricts the
    /// backends) and builds the pipelines.
    pub fn new(config: RendererConfig) -> Result<Self, RenderError> {
        let adapter = pick_adapter()?;
        let (summary, device, queue) = open_device(&adapter)?;
        let msaa = if config.msaa >= 4 { 4 } else { 1 };
        let config = RendererConfig { msaa, ..config };
        let layouts = Layouts::new(&device);
        let (scene_pipeline, shadow_pipeline) = pipelines(&device, &layouts, msaa);
        let globals = GlobalBindings::new(&device, &layouts, config.shadow_map_size);
        let (objects, objects_group) = Self::objects_buffer(&device, &layouts.objects, 1);
        Ok(Self {
            config,
            adapter: summary,
            device,
            queue,
            scene_pipeline,
            shadow_pipeline,
            globals: globals.buffer,
            bind_group: globals.scene_group,
            shadow_bind_group: globals.shadow_group,
            shadow_view: globals.shadow_view,
            objects_layout: layouts.objects,
            objects,
            objects_group,
            object_batches: 1,
            meshes: HashMap::new(),
            geometry: None,
            targets: None,
            scratch: Vec::new(),
            keys: Vec::new(),
        })
    }

    fn objects_buffer(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        batches: usize,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("objects"),
            size: BATCH_BYTES * batches as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("objects"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(BATCH_BYTES),
                }),
            }],
        });
        (buffer, group)
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.adapter
    }

    /// The settings in use.
    pub fn config(&self) -> &RendererConfig {
        &self.config
    }

    fn ensure_targets(&mut self, width: u32, height: u32) {
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, samples, format, usage| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa = self.config.msaa;
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let resolve_texture = texture(
            "resolved colour",
            1,
            COLOR_FORMAT,
            attach | wgpu::TextureUsages::COPY_SRC,
        );
        let (color, resolve) = if msaa > 1 {
            let c = texture("msaa colour", msaa, COLOR_FORMAT, attach);
            (
                c.create_view(&Default::default()),
                Some(resolve_texture.create_view(&Default::default())),
            )
        } else {
            (resolve_texture.create_view(&Default::default()), None)
        };
        let depth = texture("depth", msaa, DEPTH_FORMAT, attach).create_view(&Default::default());
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.targets = Some(Targets {
            width,
            height,
            color,
            resolve,
            resolve_texture,
            depth,
            readback,
            padded_row,
        });
    }

    /// Queues one object: caches its shape's triangles (once per shape) and its pose and
    /// material for this frame.
    fn push_object(&mut self, shape: &SharedShape, pose: &Pose, material: Material) {
        let key = std::sync::Arc::as_ptr(&shape.0) as *const () as usize;
        self.meshes.entry(key).or_insert_with(|| CpuMesh {
            _shape: shape.clone(),
            vertices: mesh::triangles(shape.as_ref())
                .map(|(v, i)| mesh::flat_vertices(&v, &i, &Pose::IDENTITY))
                .unwrap_or_default(),
        });
        let model = Mat4::from_rotation_translation(pose.rotation, pose.translation);
        let pattern = match material.pattern {
            Pattern::Solid => [0.0, 0.0, 0.0, 0.0],
            Pattern::Checker { cell, contrast } => [1.0, cell, contrast, 0.0],
            Pattern::Stripes { period, contrast } => [2.0, period / 2.0, contrast, 0.0],
        };
        let c = material.color;
        self.scratch.push(Object {
            model: model.to_cols_array_2d(),
            color: [c[0], c[1], c[2], 1.0],
            pattern,
        });
        self.keys.push(key);
    }

    /// Rebuilds the static vertex buffer if the drawn shapes changed since the last frame,
    /// and grows the object buffer if needed.
    fn ensure_geometry(&mut self) {
        if self
            .geometry
            .as_ref()
            .is_some_and(|g| g.shapes == self.keys)
        {
            return;
        }
        let mut vertices = Vec::new();
        let mut batches = Vec::new();
        for chunk in self.keys.chunks(BATCH) {
            let start = vertices.len() as u32;
            for (i, key) in chunk.iter().enumerate() {
                let object = i as u32;
                vertices.extend(
                    self.meshes[key]
                        .vertices
                        .iter()
                        .map(|v| mesh::Vertex { object, ..*v }),
                );
            }
            batches.push(start..vertices.len() as u32);
        }
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scene vertices"),
            size: (std::mem::size_of::<mesh::Vertex>() * vertices.len().max(1)) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !vertices.is_empty() {
            self.queue
                .write_buffer(&buffer, 0, bytemuck::cast_slice(&vertices));
        }
        if batches.len() > self.object_batches {
            let (buffer, group) =
                Self::objects_buffer(&self.device, &self.objects_layout, batches.len());
            self.objects = buffer;
            self.objects_group = group;
            self.object_batches = batches.len();
        }
        self.geometry = Some(Geometry {
            shapes: self.keys.clone(),
            vertices: buffer,
            batches,
        });
    }

    fn light_view_proj(&self) -> (Mat4, Vec3) {
        let c = self.config;
        let dir = Vec3::from(c.light_dir).normalize_or(Vec3::NEG_Z);
        let center = Vec3::from(c.shadow_center);
        let eye = center - dir * 3.0;
        let up = if dir.cross(Vec3::Z).length() < 1e-3 {
            Vec3::Y
        } else {
            Vec3::Z
        };
        let view = look_at_mat4(eye, center, up);
        let e = c.shadow_extent;
        let proj = orthographic(-e, e, -e, e, 0.01, 6.0);
        (proj * view, dir)
    }

    /// Renders the world as seen by `camera`.
    pub fn render(&mut self, world: &World, camera: &Camera) -> Result<Frame, RenderError> {
        camera.validate()?;
        self.ensure_targets(camera.width, camera.height);
        self.gather_objects(world);
        self.ensure_geometry();
        self.write_uniforms(camera);
        let (Some(targets), Some(geometry)) = (self.targets.as_ref(), self.geometry.as_ref())
        else {
            return Err(RenderError::Readback("no render targets".into()));
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        self.shadow_pass(&mut encoder, geometry);
        self.scene_pass(&mut encoder, targets, geometry);
        copy_to_readback(&mut encoder, targets);
        self.queue.submit([encoder.finish()]);
        self.read_back(targets)
    }

    /// Queues every visible collider in the collider set's (deterministic) order, then the
    /// visual attachments in insertion order.
    fn gather_objects(&mut self, world: &World) {
        self.scratch.clear();
        self.keys.clear();
        let physics = world.physics();
        let visuals = world.visuals();
        for (handle, collider) in physics.colliders.iter() {
            if collider.is_sensor() || visuals.is_hidden(handle) {
                continue;
            }
            let shape = collider.shared_shape().clone();
            self.push_object(&shape, collider.position(), visuals.material(handle));
        }
        for a in visuals.attachments() {
            let Some(body) = physics.bodies.get(a.body) else {
                continue;
            };
            let pose = body.position() * a.local_pose;
            self.push_object(&a.shape, &pose, a.material);
        }
    }

    /// Uploads the objects (padded to whole batches: batch k sits at k × BATCH_BYTES) and
    /// the camera's and the light's uniforms.
    fn write_uniforms(&mut self, camera: &Camera) {
        let padded = self.scratch.len().div_ceil(BATCH).max(1) * BATCH;
        self.scratch.resize(padded, Object::zeroed());
        self.queue
            .write_buffer(&self.objects, 0, bytemuck::cast_slice(&self.scratch));
        let (light_vp, dir) = self.light_view_proj();
        let globals = Globals {
            view_proj: camera.view_proj().to_cols_array_2d(),
            light_view_proj: light_vp.to_cols_array_2d(),
            light_dir: [dir.x, dir.y, dir.z, self.config.ambient.clamp(0.0, 1.0)],
            shadow: [1.0 / self.config.shadow_map_size as f32, 0.0015, 0.0, 0.0],
        };
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
    }

    fn shadow_pass(&self, encoder: &mut wgpu::CommandEncoder, geometry: &Geometry) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow pass"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.shadow_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.shadow_pipeline);
        pass.set_bind_group(0, &self.shadow_bind_group, &[]);
        draw_batches(&mut pass, geometry, &self.objects_group);
    }

    fn scene_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        geometry: &Geometry,
    ) {
        let [r, g, b] = self.config.background;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &targets.color,
                depth_slice: None,
                resolve_target: targets.resolve.as_ref(),
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &targets.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.scene_pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        draw_batches(&mut pass, geometry, &self.objects_group);
    }

    /// Waits for the frame and copies its rows out of the padded readback buffer as RGB.
    fn read_back(&self, targets: &Targets) -> Result<Frame, RenderError> {
        let slice = targets.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let (w, h) = (targets.width as usize, targets.height as usize);
        let mut rgb = Vec::with_capacity(w * h * 3);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for row in data.chunks(targets.padded_row as usize).take(h) {
                for px in row[..w * 4].chunks_exact(4) {
                    rgb.extend_from_slice(&px[..3]);
                }
            }
        }
        targets.readback.unmap();
        Ok(Frame::new(targets.width, targets.height, rgb))
    }
}

/// Copies the resolved colour into the readback buffer.
fn copy_to_readback(encoder: &mut wgpu::CommandEncoder, targets: &Targets) {
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &targets.resolve_texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &targets.readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(targets.padded_row),
                rows_per_image: Some(targets.height),
            },
        },
        wgpu::Extent3d {
            width: targets.width,
            height: targets.height,
            depth_or_array_layers: 1,
        },
    );
}
