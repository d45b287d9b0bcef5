//! What a render pass draws into and reads from, sized for a number of tiles: the
//! per-tile uniforms and shadow maps (one layer each), and the colour layers the tiles
//! resolve into, copied to one readback buffer.
//!
//! Every tile is drawn at the origin of its own texture with the same state as a lone
//! frame, so a tile's pixels are those of the single-camera frame of its scene (an atlas
//! of tiles side by side would put each at another window offset, where the rasterizer's
//! snapping and attribute interpolation round differently). The tiles resolve into
//! textures of their own, not into the layers of one array: lavapipe resolves a
//! multisampled pass into layer 0 whatever layer the resolve view names (regression test:
//! `tiles_are_the_frames_rendered_alone` in `sim/tests/render.rs`).

use super::setup::Layouts;
use super::{COLOR_FORMAT, DEPTH_FORMAT, Frame, GLOBALS_BYTES, RenderError};

/// The tiles' uniforms (one [`super::Globals`] per tile, `stride` apart), their shadow
/// maps (one layer each) and the two bind groups over them.
pub(super) struct GlobalBindings {
    pub(super) buffer: wgpu::Buffer,
    /// Bytes between two tiles' uniforms (the device's uniform offset alignment).
    pub(super) stride: u64,
    /// Tiles they hold.
    pub(super) capacity: usize,
    /// One depth view per tile's shadow-map layer (the shadow passes' attachments).
    pub(super) shadow_layers: Vec<wgpu::TextureView>,
    pub(super) scene_group: wgpu::BindGroup,
    pub(super) shadow_group: wgpu::BindGroup,
}

impl GlobalBindings {
    pub(super) fn new(
        device: &wgpu::Device,
        layouts: &Layouts,
        shadow_map_size: u32,
        capacity: usize,
    ) -> Self {
        let align = u64::from(device.limits().min_uniform_buffer_offset_alignment);
        let stride = GLOBALS_BYTES.div_ceil(align) * align;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: stride * capacity as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // At least two layers: wgpu's GL backend makes a one-layer texture a plain 2-D
        // texture, which the shader's `texture_depth_2d_array` then samples as all shadow
        // (regression test: `render_command_on_both_software_backends`).
        let shadow_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow maps"),
            size: wgpu::Extent3d {
                width: shadow_map_size,
                height: shadow_map_size,
                depth_or_array_layers: capacity.max(2) as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let shadow_array = shadow_texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let shadow_layers = layer_views(&shadow_texture, capacity);
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let globals = wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &buffer,
            offset: 0,
            size: wgpu::BufferSize::new(GLOBALS_BYTES),
        });
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layouts.scene,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals.clone(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&shadow_array),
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
                resource: globals,
            }],
        });
        Self {
            buffer,
            stride,
            capacity,
            shadow_layers,
            scene_group,
            shadow_group,
        }
    }

    /// The dynamic offset of tile `k`'s uniforms.
    pub(super) fn offset(&self, k: usize) -> u32 {
        (self.stride * k as u64) as u32
    }
}

/// One single-layer 2-D view per layer of `texture`.
fn layer_views(texture: &wgpu::Texture, layers: usize) -> Vec<wgpu::TextureView> {
    (0..layers as u32)
        .map(|layer| {
            texture.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2),
                base_array_layer: layer,
                array_layer_count: Some(1),
                ..Default::default()
            })
        })
        .collect()
}

/// The colour and depth targets of the scene passes: one multisampled colour and one
/// depth attachment that every tile's pass clears, and the texture each tile resolves
/// into, with the readback buffer of all tiles.
pub(super) struct Targets {
    pub(super) width: u32,
    pub(super) height: u32,
    /// Tiles they hold.
    pub(super) layers: usize,
    /// The multisampled colour attachment (`None` without MSAA: tiles draw into their
    /// texture directly).
    pub(super) msaa: Option<wgpu::TextureView>,
    pub(super) depth: wgpu::TextureView,
    /// Each tile's resolved colour.
    resolved: Vec<wgpu::Texture>,
    /// A view of each.
    pub(super) tile_views: Vec<wgpu::TextureView>,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl Targets {
    pub(super) fn new(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        layers: usize,
        msaa: u32,
    ) -> Self {
        let texture = |label, samples, format, usage, layers: usize| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: layers as u32,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let copy = wgpu::TextureUsages::COPY_SRC;
        let resolved: Vec<wgpu::Texture> = (0..layers)
            .map(|_| texture("tile", 1, COLOR_FORMAT, attach | copy, 1))
            .collect();
        let msaa_view = (msaa > 1).then(|| {
            texture("msaa colour", msaa, COLOR_FORMAT, attach, 1).create_view(&Default::default())
        });
        let depth =
            texture("depth", msaa, DEPTH_FORMAT, attach, 1).create_view(&Default::default());
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(height) * layers as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            width,
            height,
            layers,
            msaa: msaa_view,
            depth,
            tile_views: resolved
                .iter()
                .map(|t| t.create_view(&Default::default()))
                .collect(),
            resolved,
            readback,
            padded_row,
        }
    }

    /// Whether these targets hold `tiles` tiles of this size.
    pub(super) fn fit(&self, width: u32, height: u32, tiles: usize) -> bool {
        self.width == width && self.height == height && self.layers >= tiles
    }

    /// Bytes of `tiles` tiles in the readback buffer.
    fn bytes(&self, tiles: usize) -> u64 {
        u64::from(self.padded_row) * u64::from(self.height) * tiles as u64
    }

    /// Copies the first `tiles` tiles' colour into the readback buffer, one after another.
    pub(super) fn copy_to_readback(&self, encoder: &mut wgpu::CommandEncoder, tiles: usize) {
        for (k, texture) in self.resolved.iter().take(tiles).enumerate() {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &self.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: self.bytes(k),
                        bytes_per_row: Some(self.padded_row),
                        rows_per_image: Some(self.height),
                    },
                },
                wgpu::Extent3d {
                    width: self.width,
                    height: self.height,
                    depth_or_array_layers: 1,
                },
            );
        }
    }

    /// Waits for the submitted work and copies each of the first `tiles` tiles out of the
    /// padded readback buffer as an RGB frame.
    pub(super) fn read_back(
        &self,
        device: &wgpu::Device,
        tiles: usize,
    ) -> Result<Vec<Frame>, RenderError> {
        let readback = |e: &dyn std::fmt::Display| RenderError::Readback(e.to_string());
        let slice = self.readback.slice(..self.bytes(tiles));
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| readback(&e))?;
        rx.recv()
            .map_err(|e| readback(&e))?
            .map_err(|e| readback(&e))?;
        let (w, h) = (self.width as usize, self.height as usize);
        let layer_bytes = self.padded_row as usize * h;
        let mut frames = Vec::with_capacity(tiles);
        {
            let data = slice.get_mapped_range().map_err(|e| readback(&e))?;
            for layer in data.chunks(layer_bytes).take(tiles) {
                let mut rgb = Vec::with_capacity(w * h * 3);
                for row in layer.chunks(self.padded_row as usize).take(h) {
                    for px in row[..w * 4].chunks_exact(4) {
                        rgb.extend_from_slice(&px[..3]);
                    }
                }
                frames.push(Frame::new(self.width, self.height, rgb));
            }
        }
        self.readback.unmap();
        Ok(frames)
    }
}
