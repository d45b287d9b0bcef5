//! Off-screen rendering of a [`World`] with wgpu: render to texture, copy to a buffer,
//! read back. No window and no display server; on a machine without a GPU it runs on
//! Mesa's software rasterizers (Vulkan lavapipe or GL llvmpipe through EGL surfaceless).
//!
//! One [`Renderer`] is reused for a whole episode: pipelines, meshes, targets and the
//! readback buffer are created once (targets again only when the image size or the number
//! of tiles grows).
//!
//! [`Renderer::render_tiles`] renders many worlds, each from its own camera, as tiles of
//! one submission with one readback: the fixed cost of a frame (submit, map, poll) is paid
//! once for all of them. Each tile is drawn into its own layer exactly as a lone frame is,
//! so a tile is byte for byte the frame [`Renderer::render`] gives for its scene, whatever
//! the other tiles hold.

mod camera;
mod mesh;
mod output;
mod setup;
mod targets;

pub use camera::{Camera, MAX_SIZE};
pub use output::{Frame, save_gif, save_png};

use crate::World;
use crate::visual::{Material, Pattern};
use bytemuck::{Pod, Zeroable};
use rapier3d::glamx::glam::camera::rh::{proj::directx::orthographic, view::look_at_mat4};
use rapier3d::glamx::{Mat4, Vec3};
use rapier3d::prelude::{Pose, SharedShape};
use std::collections::HashMap;
use std::sync::{Mutex, PoisonError};
use targets::{GlobalBindings, Targets};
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
    /// Tiles of one render whose cameras differ in image size.
    #[error(
        "tile {tile} is {width}x{height} but tile 0 is {first_width}x{first_height}: the tiles \
         of one render share one image size"
    )]
    TileSize {
        /// The offending tile.
        tile: usize,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// Tile 0's width.
        first_width: u32,
        /// Tile 0's height.
        first_height: u32,
    },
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
/// Bytes of one tile's [`Globals`].
const GLOBALS_BYTES: u64 = std::mem::size_of::<Globals>() as u64;
/// The most tiles one submission renders; [`Renderer::render_tiles`] splits larger
/// requests.
pub const MAX_TILES: usize = 256;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The cache key of a shape: the address of its shared data.
fn shape_key(shape: &SharedShape) -> usize {
    std::sync::Arc::as_ptr(&shape.0) as *const () as usize
}

/// A shape's flat-shaded triangles, kept with the shape so its address (the cache key) is
/// never reused while cached. Dropped once nothing but the cache holds the shape.
struct CpuMesh {
    shape: SharedShape,
    vertices: Vec<mesh::Vertex>,
}

/// A tile's static vertex buffer, rebuilt only when the set of drawn shapes changes. It
/// holds the shapes, so their addresses (the comparison keys) stay theirs.
struct Geometry {
    keys: Vec<usize>,
    _shapes: Vec<SharedShape>,
    vertices: wgpu::Buffer,
    batches: Vec<std::ops::Range<u32>>,
}

/// What one tile draws: its objects' uniforms (whole batches of [`BATCH`]), its
/// geometry, and this frame's objects in drawing order.
struct Tile {
    objects: wgpu::Buffer,
    objects_group: wgpu::BindGroup,
    object_batches: usize,
    geometry: Option<Geometry>,
    scratch: Vec<Object>,
    keys: Vec<usize>,
    shapes: Vec<SharedShape>,
}

impl Tile {
    fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> Self {
        let (objects, objects_group) = objects_buffer(device, layout, 1);
        Self {
            objects,
            objects_group,
            object_batches: 1,
            geometry: None,
            scratch: Vec::new(),
            keys: Vec::new(),
            shapes: Vec::new(),
        }
    }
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

/// An off-screen renderer.
///
/// On the GL backend every renderer of a process takes turns (`GL_TURN`): its builds,
/// frames and drop run one at a time, whichever thread holds it. Other backends render on
/// many threads at once.
pub struct Renderer {
    /// `None` only while it drops.
    core: Option<Core>,
}

/// What a [`Renderer`] holds: its device and everything made on it.
struct Core {
    config: RendererConfig,
    adapter: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    layouts: setup::Layouts,
    scene_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    globals: GlobalBindings,
    meshes: HashMap<usize, CpuMesh>,
    tiles: Vec<Tile>,
    targets: Option<Targets>,
    /// Tiles one submission renders ([`MAX_TILES`] or the device's layer limit).
    max_tiles: usize,
    /// Whether the adapter is a GL one.
    gl: bool,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.core {
            Some(core) => core.fmt(f),
            None => f.write_str("Renderer (dropping)"),
        }
    }
}

impl std::fmt::Debug for Core {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter)
            .field("config", &self.config)
            .field("meshes", &self.meshes.len())
            .field("tiles", &self.tiles.len())
            .finish()
    }
}

/// Held while a renderer is built; `true` once the process's first frame is drawn.
///
/// Mesa's software drivers (lavapipe, llvmpipe) compile shaders with LLVM, whose one-time
/// set-up in a process has been reported to corrupt the heap when two threads compile at
/// once (llvm/llvm-project#105547, in lavapipe). The pipeline has aborted once with glibc's
/// `malloc(): unsorted double linked list corrupted` while two tasks' demonstrations built
/// their renderers on two threads (docs/evaluation.md). Building renderers in turn, and
/// drawing the process's first frame on one thread before any other renderer exists, keeps
/// that set-up on one thread: a precaution against the reported race, not a fix of a
/// reproduced bug.
static FIRST_FRAME: Mutex<bool> = Mutex::new(false);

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

/// Held by a GL renderer while it builds, renders a frame or drops.
///
/// Mesa's llvmpipe (GL through EGL) has crashed with signal 11 inside `swrast_dri.so` while
/// two selections rendered on two threads, each with its own renderer and GL context
/// (docs/simulation.md). Nothing in wgpu's GL backend orders calls of different devices, so
/// the renderers of a process take turns on GL. Turns change no frame.
static GL_TURN: Mutex<()> = Mutex::new(());

fn gl_turn() -> std::sync::MutexGuard<'static, ()> {
    GL_TURN.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The adapter a renderer built now would run on (the choice [`Renderer::new`] makes, with
/// `WGPU_BACKEND` read the same way), without opening a device: what a result records
/// beside the CPU it was measured on.
pub fn adapter_summary() -> Result<AdapterSummary, RenderError> {
    let _turn = gl_turn();
    setup::pick_adapter().map(|a| setup::summary(&a.get_info()))
}

impl std::fmt::Display for AdapterSummary {
    /// `name (backend, device type)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.backend, self.device_type)
    }
}

impl Renderer {
    /// Picks an adapter (a real GPU first, then software; `WGPU_BACKEND` restricts the
    /// backends) and builds the pipelines. Renderers are built one at a time in a process,
    /// and before the first one a throwaway renderer draws one small frame alone: Mesa's
    /// software drivers set LLVM up at their first shader compilation, which has been
    /// reported to race between threads (llvm/llvm-project#105547). Neither changes any
    /// frame a renderer gives.
    pub fn new(config: RendererConfig) -> Result<Self, RenderError> {
        let mut drawn = FIRST_FRAME.lock().unwrap_or_else(PoisonError::into_inner);
        // Building opens a device (GL: a context), so it waits for GL renderers' turns.
        let _turn = gl_turn();
        if !*drawn {
            Core::build(config)?.draw_one_frame()?;
            *drawn = true;
        }
        Ok(Self {
            core: Some(Core::build(config)?),
        })
    }

    fn core(&self) -> &Core {
        self.core
            .as_ref()
            .expect("a renderer has its core until it drops")
    }

    /// `GL_TURN` where the renderer is a GL one, nothing otherwise.
    fn turn(&self) -> Option<std::sync::MutexGuard<'static, ()>> {
        self.core.as_ref().is_some_and(|c| c.gl).then(gl_turn)
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.core().adapter
    }

    /// The settings in use.
    pub fn config(&self) -> &RendererConfig {
        &self.core().config
    }

    /// Renders the world as seen by `camera`.
    pub fn render(&mut self, world: &World, camera: &Camera) -> Result<Frame, RenderError> {
        self.render_tiles(&[(world, camera)])?
            .pop()
            .ok_or_else(|| RenderError::Readback("no frame came back".into()))
    }

    /// Renders each world as seen by its camera, as tiles of one submission with one
    /// readback (more than [`MAX_TILES`] take several). Tile `k` is byte for byte the frame
    /// [`Renderer::render`] gives for `views[k]`. All cameras share one image size.
    ///
    /// ```no_run
    /// # use dpl_sim::{WorldBuilder, render::{Camera, Renderer, RendererConfig}};
    /// let worlds = [WorldBuilder::new().build()?, WorldBuilder::new().build()?];
    /// let camera = Camera::new([1.0, 0.0, 1.0], [0.0; 3], [0.0, 0.0, 1.0], 45.0, 64, 64);
    /// let mut renderer = Renderer::new(RendererConfig::default())?;
    /// let views: Vec<_> = worlds.iter().map(|w| (w, &camera)).collect();
    /// let frames = renderer.render_tiles(&views)?;
    /// assert_eq!(frames.len(), 2);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn render_tiles(&mut self, views: &[(&World, &Camera)]) -> Result<Vec<Frame>, RenderError> {
        let _turn = self.turn();
        let core = self.core.as_mut();
        core.expect("a renderer has its core until it drops")
            .render_tiles(views)
    }
}

impl Drop for Renderer {
    /// Frees the device (GL: in a turn).
    fn drop(&mut self) {
        let _turn = self.turn();
        drop(self.core.take());
    }
}

impl Core {
    /// One small frame of a cube: the driver's first shader compilations of the process.
    fn draw_one_frame(mut self) -> Result<(), RenderError> {
        let Ok(mut world) = crate::WorldBuilder::new().build() else {
            return Ok(());
        };
        crate::scene::BoxBuilder::cube(0.1, 0.1)
            .position([0.0, 0.0, 0.05])
            .build(&mut world);
        let camera = Camera::new([0.6, 0.2, 0.5], [0.0; 3], [0.0, 0.0, 1.0], 45.0, 8, 8);
        self.render(&world, &camera).map(|_| ())
    }

    /// A renderer's core on the adapter [`setup::pick_adapter`] picks (its caller holds
    /// `FIRST_FRAME` and `GL_TURN`).
    fn build(config: RendererConfig) -> Result<Self, RenderError> {
        let adapter = setup::pick_adapter()?;
        let gl = adapter.get_info().backend == wgpu::Backend::Gl;
        let (summary, device, queue) = setup::open_device(&adapter)?;
        let msaa = if config.msaa >= 4 { 4 } else { 1 };
        let config = RendererConfig { msaa, ..config };
        let layouts = setup::Layouts::new(&device);
        let (scene_pipeline, shadow_pipeline) = setup::pipelines(&device, &layouts, msaa);
        let globals = GlobalBindings::new(&device, &layouts, config.shadow_map_size, 1);
        let max_tiles = MAX_TILES.min(device.limits().max_texture_array_layers as usize);
        Ok(Self {
            config,
            adapter: summary,
            device,
            queue,
            layouts,
            scene_pipeline,
            shadow_pipeline,
            globals,
            meshes: HashMap::new(),
            tiles: Vec::new(),
            targets: None,
            max_tiles,
            gl,
        })
    }

    /// [`Renderer::render`] (no turn taken).
    fn render(&mut self, world: &World, camera: &Camera) -> Result<Frame, RenderError> {
        self.render_tiles(&[(world, camera)])?
            .pop()
            .ok_or_else(|| RenderError::Readback("no frame came back".into()))
    }

    /// [`Renderer::render_tiles`] (no turn taken).
    fn render_tiles(&mut self, views: &[(&World, &Camera)]) -> Result<Vec<Frame>, RenderError> {
        let Some((_, first)) = views.first() else {
            return Ok(Vec::new());
        };
        for (tile, (_, camera)) in views.iter().enumerate() {
            camera.validate()?;
            if (camera.width, camera.height) != (first.width, first.height) {
                return Err(RenderError::TileSize {
                    tile,
                    width: camera.width,
                    height: camera.height,
                    first_width: first.width,
                    first_height: first.height,
                });
            }
        }
        let mut frames = Vec::with_capacity(views.len());
        for chunk in views.chunks(self.max_tiles) {
            frames.extend(self.render_chunk(chunk)?);
        }
        self.meshes
            .retain(|_, m| std::sync::Arc::strong_count(&m.shape.0) > 1);
        Ok(frames)
    }

    /// One submission: every tile's shadow and scene pass, one copy, one readback.
    fn render_chunk(&mut self, views: &[(&World, &Camera)]) -> Result<Vec<Frame>, RenderError> {
        let (width, height) = (views[0].1.width, views[0].1.height);
        self.ensure_capacity(width, height, views.len());
        for (k, (world, camera)) in views.iter().enumerate() {
            self.gather_objects(k, world);
            self.ensure_geometry(k);
            self.write_uniforms(k, camera);
        }
        let Some(targets) = self.targets.as_ref() else {
            return Err(RenderError::Readback("no render targets".into()));
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("tiles"),
            });
        for k in 0..views.len() {
            self.shadow_pass(&mut encoder, k);
        }
        for k in 0..views.len() {
            self.scene_pass(&mut encoder, targets, k);
        }
        targets.copy_to_readback(&mut encoder, views.len());
        self.queue.submit([encoder.finish()]);
        targets.read_back(&self.device, views.len())
    }

    /// Grows the tiles, their uniforms and shadow maps, and the targets to hold `tiles`
    /// tiles of `width` × `height`.
    fn ensure_capacity(&mut self, width: u32, height: u32, tiles: usize) {
        while self.tiles.len() < tiles {
            self.tiles
                .push(Tile::new(&self.device, &self.layouts.objects));
        }
        if self.globals.capacity < tiles {
            self.globals = GlobalBindings::new(
                &self.device,
                &self.layouts,
                self.config.shadow_map_size,
                tiles,
            );
        }
        if !self
            .targets
            .as_ref()
            .is_some_and(|t| t.fit(width, height, tiles))
        {
            let layers = tiles.max(self.targets.as_ref().map_or(0, |t| t.layers));
            self.targets = Some(Targets::new(
                &self.device,
                width,
                height,
                layers,
                self.config.msaa,
            ));
        }
    }

    /// Queues every visible collider of `world` for tile `k` in the collider set's
    /// (deterministic) order, then the visual attachments in insertion order.
    fn gather_objects(&mut self, k: usize, world: &World) {
        let tile = &mut self.tiles[k];
        tile.scratch.clear();
        tile.keys.clear();
        tile.shapes.clear();
        let physics = world.physics();
        let visuals = world.visuals();
        for (handle, collider) in physics.colliders.iter() {
            if collider.is_sensor() || visuals.is_hidden(handle) {
                continue;
            }
            let shape = collider.shared_shape();
            push_object(
                &mut self.meshes,
                tile,
                shape,
                collider.position(),
                visuals.material(handle),
            );
        }
        for a in visuals.attachments() {
            let Some(body) = physics.bodies.get(a.body) else {
                continue;
            };
            let pose = body.position() * a.local_pose;
            push_object(&mut self.meshes, tile, &a.shape, &pose, a.material);
        }
    }

    /// Rebuilds tile `k`'s vertex buffer if its drawn shapes changed since its last frame,
    /// and grows its object buffer if needed.
    fn ensure_geometry(&mut self, k: usize) {
        let tile = &mut self.tiles[k];
        if tile.geometry.as_ref().is_some_and(|g| g.keys == tile.keys) {
            return;
        }
        let mut vertices = Vec::new();
        let mut batches = Vec::new();
        for chunk in tile.keys.chunks(BATCH) {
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
        if batches.len() > tile.object_batches {
            let (buffer, group) =
                objects_buffer(&self.device, &self.layouts.objects, batches.len());
            tile.objects = buffer;
            tile.objects_group = group;
            tile.object_batches = batches.len();
        }
        tile.geometry = Some(Geometry {
            keys: tile.keys.clone(),
            _shapes: tile.shapes.clone(),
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

    /// Uploads tile `k`'s objects (padded to whole batches: batch b sits at b ×
    /// BATCH_BYTES) and its camera's and the light's uniforms.
    fn write_uniforms(&mut self, k: usize, camera: &Camera) {
        let (light_vp, dir) = self.light_view_proj();
        let tile = &mut self.tiles[k];
        let padded = tile.scratch.len().div_ceil(BATCH).max(1) * BATCH;
        tile.scratch.resize(padded, Object::zeroed());
        self.queue
            .write_buffer(&tile.objects, 0, bytemuck::cast_slice(&tile.scratch));
        let globals = Globals {
            view_proj: camera.view_proj().to_cols_array_2d(),
            light_view_proj: light_vp.to_cols_array_2d(),
            light_dir: [dir.x, dir.y, dir.z, self.config.ambient.clamp(0.0, 1.0)],
            shadow: [
                1.0 / self.config.shadow_map_size as f32,
                0.0015,
                k as f32,
                0.0,
            ],
        };
        self.queue.write_buffer(
            &self.globals.buffer,
            u64::from(self.globals.offset(k)),
            bytemuck::bytes_of(&globals),
        );
    }

    fn shadow_pass(&self, encoder: &mut wgpu::CommandEncoder, k: usize) {
        let tile = &self.tiles[k];
        let Some(geometry) = tile.geometry.as_ref() else {
            return;
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow pass"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.globals.shadow_layers[k],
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
        pass.set_bind_group(0, &self.globals.shadow_group, &[self.globals.offset(k)]);
        draw_batches(&mut pass, geometry, &tile.objects_group);
    }

    fn scene_pass(&self, encoder: &mut wgpu::CommandEncoder, targets: &Targets, k: usize) {
        let tile = &self.tiles[k];
        let [r, g, b] = self.config.background;
        let layer = &targets.tile_views[k];
        // The multisampled colour is only read by the resolve at the end of the pass.
        let (view, resolve_target, store) = match &targets.msaa {
            Some(msaa) => (msaa, Some(layer), wgpu::StoreOp::Discard),
            None => (layer, None, wgpu::StoreOp::Store),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store,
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
        if let Some(geometry) = tile.geometry.as_ref() {
            pass.set_pipeline(&self.scene_pipeline);
            pass.set_bind_group(0, &self.globals.scene_group, &[self.globals.offset(k)]);
            draw_batches(&mut pass, geometry, &tile.objects_group);
        }
    }
}

/// Queues one object on `tile`: caches its shape's triangles (once per shape) and its
/// pose and material for this frame.
fn push_object(
    meshes: &mut HashMap<usize, CpuMesh>,
    tile: &mut Tile,
    shape: &SharedShape,
    pose: &Pose,
    material: Material,
) {
    let key = shape_key(shape);
    meshes.entry(key).or_insert_with(|| CpuMesh {
        shape: shape.clone(),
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
    tile.scratch.push(Object {
        model: model.to_cols_array_2d(),
        color: [c[0], c[1], c[2], 1.0],
        pattern,
    });
    tile.keys.push(key);
    tile.shapes.push(shape.clone());
}
