//! The face renderer: wgpu pipelines that draw posed faces into any colour target — the app's
//! viewport texture or a headless [`OffscreenTarget`] — with the same shading, so what the player
//! shows, what `facetalk-viewer render` writes and what the golden-image tests compare are one
//! code path. It knows nothing of egui or of file formats.
//!
//! - [`gpu`]: a device without a window (lavapipe in CI);
//! - [`camera`]: the orbit camera;
//! - [`look`]: lights, surface looks per material and backgrounds;
//! - [`face`]: a face's GPU buffers, updated each frame with posed positions and normals;
//! - [`target`]: offscreen colour and depth textures and their read-back.

pub mod camera;
pub mod face;
pub mod gpu;
pub mod look;
pub mod target;

use bytemuck::{Pod, Zeroable};
use thiserror::Error;

pub use camera::OrbitCamera;
pub use face::GpuFace;
pub use gpu::Gpu;
pub use look::{Background, SurfaceLook};
pub use target::OffscreenTarget;

/// The colour format of every target the renderer draws into.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// The depth format of every target.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The renderer could not be set up or could not draw.
#[derive(Debug, Error)]
pub enum RenderError {
    /// No GPU adapter (not even a software one such as lavapipe) was found.
    #[error(
        "no graphics adapter found ({0}); install a Vulkan driver, e.g. mesa-vulkan-drivers for lavapipe"
    )]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("cannot create a graphics device: {0}")]
    Device(String),
    /// Reading a rendered image back failed.
    #[error("cannot read the rendered image back: {0}")]
    Readback(String),
    /// A size that cannot be rendered.
    #[error("cannot render at {width}×{height}: sizes must be 1–{max} pixels")]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// The device's largest texture side.
        max: u32,
    },
}

/// What every frame is drawn with, besides the faces and cameras.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// What is behind the face.
    pub background: Background,
    /// Draw the triangle edges over the shaded surface.
    pub wireframe: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            background: Background::Studio,
            wireframe: false,
        }
    }
}

/// A rectangle of the target in pixels, `x, y` from the top left.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// Left edge.
    pub x: u32,
    /// Top edge.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl PixelRect {
    /// `count` equal side-by-side columns of a `width × height` target.
    pub fn columns(width: u32, height: u32, count: u32) -> Vec<Self> {
        let count = count.max(1);
        (0..count)
            .map(|i| {
                let x = width * i / count;
                let next = width * (i + 1) / count;
                Self {
                    x,
                    y: 0,
                    width: (next - x).max(1),
                    height,
                }
            })
            .collect()
    }
}

/// One face drawn through one camera into one rectangle of the target.
pub struct Slot<'a> {
    /// The posed face.
    pub face: &'a GpuFace,
    /// The camera.
    pub camera: &'a OrbitCamera,
    /// Where in the target.
    pub rect: PixelRect,
}

/// The per-view uniform block of `face.wgsl`: light directions are unit vectors in world space,
/// light colours are multiplied by their intensities.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    key_dir: [f32; 4],
    key_color: [f32; 4],
    fill_dir: [f32; 4],
    fill_color: [f32; 4],
    rim_dir: [f32; 4],
    rim_color: [f32; 4],
    sky: [f32; 4],
    ground: [f32; 4],
    wire: [f32; 4],
}

/// The uniform block of `backdrop.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct BackdropUniform {
    top: [f32; 4],
    bottom: [f32; 4],
    params: [f32; 4],
}

/// Pipelines and layouts for one colour format and sample count.
pub struct FaceRenderer {
    face_pipeline: wgpu::RenderPipeline,
    wire_pipeline: wgpu::RenderPipeline,
    backdrop_pipeline: wgpu::RenderPipeline,
    view_layout: wgpu::BindGroupLayout,
    surface_layout: wgpu::BindGroupLayout,
    backdrop_buffer: wgpu::Buffer,
    backdrop_group: wgpu::BindGroup,
    sample_count: u32,
}

fn uniform_layout(device: &wgpu::Device, label: &str) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    })
}

/// Position + normal (buffer 0, rewritten every frame) and colour (buffer 1, fixed).
const FACE_BUFFERS: [Option<wgpu::VertexBufferLayout<'static>>; 2] = [
    Some(wgpu::VertexBufferLayout {
        array_stride: 24,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
    }),
    Some(wgpu::VertexBufferLayout {
        array_stride: 16,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &wgpu::vertex_attr_array![2 => Float32x4],
    }),
];

impl FaceRenderer {
    /// Pipelines drawing into [`COLOR_FORMAT`] targets with `sample_count` samples per pixel (1,
    /// or 4 for multisampling).
    pub fn new(device: &wgpu::Device, sample_count: u32) -> Self {
        let face_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("face.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("face.wgsl").into()),
        });
        let backdrop_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("backdrop.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("backdrop.wgsl").into()),
        });
        let view_layout = uniform_layout(device, "view");
        let surface_layout = uniform_layout(device, "surface");
        let backdrop_layout = uniform_layout(device, "backdrop");
        let face_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("face"),
            bind_group_layouts: &[Some(&view_layout), Some(&surface_layout)],
            immediate_size: 0,
        });
        let wire_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("wire"),
            bind_group_layouts: &[Some(&view_layout)],
            immediate_size: 0,
        });
        let backdrop_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("backdrop"),
                bind_group_layouts: &[Some(&backdrop_layout)],
                immediate_size: 0,
            });
        let multisample = wgpu::MultisampleState {
            count: sample_count,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        let depth = |write: bool| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let color_target = |blend: Option<wgpu::BlendState>| {
            [Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend,
                write_mask: wgpu::ColorWrites::ALL,
            })]
        };
        let face_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("face"),
            layout: Some(&face_layout),
            vertex: wgpu::VertexState {
                module: &face_module,
                entry_point: Some("vs_face"),
                compilation_options: Default::default(),
                buffers: &FACE_BUFFERS,
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(depth(true)),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &face_module,
                entry_point: Some("fs_face"),
                compilation_options: Default::default(),
                targets: &color_target(None),
            }),
            multiview_mask: None,
            cache: None,
        });
        let wire_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("wire"),
            layout: Some(&wire_layout),
            vertex: wgpu::VertexState {
                module: &face_module,
                entry_point: Some("vs_wire"),
                compilation_options: Default::default(),
                buffers: &FACE_BUFFERS[..1],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..Default::default()
            },
            depth_stencil: Some(depth(false)),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &face_module,
                entry_point: Some("fs_wire"),
                compilation_options: Default::default(),
                targets: &color_target(Some(wgpu::BlendState::ALPHA_BLENDING)),
            }),
            multiview_mask: None,
            cache: None,
        });
        let backdrop_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("backdrop"),
            layout: Some(&backdrop_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &backdrop_module,
                entry_point: Some("vs_backdrop"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::Always),
                ..depth(false)
            }),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &backdrop_module,
                entry_point: Some("fs_backdrop"),
                compilation_options: Default::default(),
                targets: &color_target(None),
            }),
            multiview_mask: None,
            cache: None,
        });
        let backdrop_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("backdrop"),
            size: std::mem::size_of::<BackdropUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let backdrop_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("backdrop"),
            layout: &backdrop_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: backdrop_buffer.as_entire_binding(),
            }],
        });
        Self {
            face_pipeline,
            wire_pipeline,
            backdrop_pipeline,
            view_layout,
            surface_layout,
            backdrop_buffer,
            backdrop_group,
            sample_count,
        }
    }

    /// Samples per pixel the pipelines were built for.
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// Draws `slots` over `settings.background` into `target`, recording into `encoder`.
    pub fn render(
        &self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: &OffscreenTarget,
        slots: &[Slot<'_>],
        settings: &RenderSettings,
    ) {
        let backdrop = settings.background.gradient();
        if let Some((top, bottom, vignette)) = backdrop {
            let uniform = BackdropUniform {
                top: [top[0], top[1], top[2], 1.0],
                bottom: [bottom[0], bottom[1], bottom[2], 1.0],
                params: [vignette, 0.0, 0.0, 0.0],
            };
            queue.write_buffer(&self.backdrop_buffer, 0, bytemuck::bytes_of(&uniform));
        }
        for slot in slots {
            let aspect = slot.rect.width as f32 / slot.rect.height.max(1) as f32;
            let uniform = view_uniform(slot.camera, aspect, settings.background);
            queue.write_buffer(slot.face.view_buffer(), 0, bytemuck::bytes_of(&uniform));
        }
        // Single-sample targets copy their background, painted once, under the frame; a
        // multisampled one (which cannot be copied into) draws it in the pass.
        let cached = backdrop.and(target.backdrop());
        if let Some(cache) = cached {
            if cache.mark_painted(settings.background) {
                self.paint_backdrop(encoder, cache.view(), target.depth_view());
            }
            target.copy_backdrop(cache, encoder);
        }
        let load = if cached.is_some() {
            wgpu::LoadOp::Load
        } else {
            wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT)
        };
        let (view, resolve) = target.attachment();
        let mut pass = begin_pass(encoder, "faces", view, resolve, load, target.depth_view());
        if backdrop.is_some() && cached.is_none() {
            self.draw_backdrop(&mut pass);
        }
        for slot in slots {
            let r = slot.rect;
            pass.set_viewport(
                r.x as f32,
                r.y as f32,
                r.width as f32,
                r.height as f32,
                0.0,
                1.0,
            );
            pass.set_scissor_rect(r.x, r.y, r.width, r.height);
            slot.face.draw(&mut pass, &self.face_pipeline);
            if settings.wireframe {
                slot.face.draw_edges(&mut pass, &self.wire_pipeline);
            }
        }
    }

    /// Paints the background (its uniform already written) into `view`, with `depth` (of the
    /// same size) as the depth attachment the backdrop pipeline expects.
    fn paint_backdrop(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        depth: &wgpu::TextureView,
    ) {
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        let mut pass = begin_pass(encoder, "background", view, None, clear, depth);
        self.draw_backdrop(&mut pass);
    }

    /// Draws the background's full-screen triangle.
    fn draw_backdrop(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.backdrop_pipeline);
        pass.set_bind_group(0, &self.backdrop_group, &[]);
        pass.draw(0..3, 0..1);
    }

    /// Uploads `mesh` at its rest pose, as a [`GpuFace`].
    pub fn upload(&self, device: &wgpu::Device, mesh: &facetalk_core::Mesh) -> GpuFace {
        GpuFace::new(device, &self.view_layout, &self.surface_layout, mesh)
    }
}

/// A render pass into `view` (resolved into `resolve` when multisampled), its colour loaded with
/// `load`, its depth cleared and discarded after the pass.
fn begin_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    resolve: Option<&wgpu::TextureView>,
    load: wgpu::LoadOp<wgpu::Color>,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: resolve,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// The camera and the portrait lights, placed relative to the camera so that the face stays
/// lit the same way as it is orbited.
fn view_uniform(camera: &OrbitCamera, aspect: f32, background: Background) -> ViewUniform {
    let lights = look::Lights::portrait();
    let basis = camera.basis();
    let to_world = |d: [f32; 3]| (basis * glam::Vec3::from(d)).normalize();
    let dir = |d: [f32; 3]| {
        let w = to_world(d);
        [w.x, w.y, w.z, 0.0]
    };
    let rgb = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
    let radiance = |c: [f32; 3], intensity: f32| rgb(c.map(|x| x * intensity));
    let eye = camera.eye();
    ViewUniform {
        view_proj: camera.view_projection(aspect).to_cols_array_2d(),
        eye: [eye.x, eye.y, eye.z, 1.0],
        key_dir: dir(lights.key.direction),
        key_color: radiance(lights.key.color, lights.key.intensity),
        fill_dir: dir(lights.fill.direction),
        fill_color: radiance(lights.fill.color, lights.fill.intensity),
        rim_dir: dir(lights.rim.direction),
        rim_color: radiance(lights.rim.color, lights.rim.intensity),
        sky: rgb(lights.sky),
        ground: rgb(lights.ground),
        wire: background.wire_color(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_tile_the_width() {
        let cols = PixelRect::columns(101, 50, 2);
        assert_eq!(cols[0].x, 0);
        assert_eq!(cols[0].width + cols[1].width, 101);
        assert_eq!(cols[1].x, cols[0].width);
        assert_eq!(PixelRect::columns(64, 64, 0).len(), 1);
    }
}
