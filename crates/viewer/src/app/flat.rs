//! Flat fills and 1:1 image copies drawn inside egui's render pass by paint callbacks.
//!
//! egui-wgpu draws every shape with one fragment shader (a texture sample, and a hand-filtered
//! path and dithering behind uniform branches): on lavapipe a plain rectangle costs about 33 ns
//! per pixel through it, nine times the 3D view's opaque backdrop, so the player window's panel
//! backgrounds and the 3D view's image took most of its frame. These pipelines paint the
//! same pixels with a fragment stage that returns a constant or loads one texel. The player uses
//! them for its large opaque areas wherever it has a wgpu renderer; egui's blending is kept, so
//! the window looks the same.

use egui_wgpu::{CallbackResources, CallbackTrait, RenderState};

/// Paints flat rectangles and images into the window through the pipelines installed in its
/// egui-wgpu renderer (once per renderer).
#[derive(Clone, Debug)]
pub struct FlatPainter {
    /// Whether the window's format is sRGB (colours are then given linear).
    srgb_target: bool,
    /// The layout of [`FlatImage`]'s bind group.
    image_layout: wgpu::BindGroupLayout,
}

/// An image the painter copies 1:1 into a rectangle of the window: a bind group of its texture.
pub struct FlatImage {
    group: wgpu::BindGroup,
}

/// The pipelines, kept in the renderer's callback resources.
struct FlatPipelines {
    fill: wgpu::RenderPipeline,
    copy: wgpu::RenderPipeline,
    image_layout: wgpu::BindGroupLayout,
}

/// One paint callback.
enum FlatPaint {
    Fill(wgpu::Color),
    Image(wgpu::BindGroup),
}

impl FlatPainter {
    /// The painter for `render_state`'s window, installing its pipelines there on first use.
    pub fn new(render_state: &RenderState) -> Self {
        let mut renderer = render_state.renderer.write();
        let resources = &mut renderer.callback_resources;
        let image_layout = match resources.get::<FlatPipelines>() {
            Some(pipelines) => pipelines.image_layout.clone(),
            None => {
                let pipelines =
                    FlatPipelines::new(&render_state.device, render_state.target_format);
                let layout = pipelines.image_layout.clone();
                resources.insert(pipelines);
                layout
            }
        };
        Self {
            srgb_target: render_state.target_format.is_srgb(),
            image_layout,
        }
    }

    /// A shape filling `rect` with the opaque `color` (its alpha is ignored).
    pub fn fill(&self, rect: egui::Rect, color: egui::Color32) -> egui::Shape {
        let [r, g, b, _] = if self.srgb_target {
            egui::Rgba::from(color).to_array()
        } else {
            color.to_normalized_gamma_f32()
        };
        let color = wgpu::Color {
            r: f64::from(r),
            g: f64::from(g),
            b: f64::from(b),
            a: 1.0,
        };
        egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
            rect,
            FlatPaint::Fill(color),
        ))
    }

    /// `view` (a gamma-encoded `Rgba8Unorm` view, premultiplied as egui's textures) prepared for
    /// [`FlatPainter::image`].
    pub fn prepare_image(&self, device: &wgpu::Device, view: &wgpu::TextureView) -> FlatImage {
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("flat image"),
            layout: &self.image_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(view),
            }],
        });
        FlatImage { group }
    }

    /// A shape copying `image` into `rect`, blended as egui blends its images; `image` should
    /// have `rect`'s size in pixels ([`pixel_size`]).
    pub fn image(&self, rect: egui::Rect, image: &FlatImage) -> egui::Shape {
        egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
            rect,
            FlatPaint::Image(image.group.clone()),
        ))
    }
}

/// The size in pixels of the viewport egui gives a paint callback at `rect` (each edge rounded
/// to a pixel, as egui-wgpu does).
pub fn pixel_size(rect: egui::Rect, pixels_per_point: f32) -> (u32, u32) {
    let px = |a: f32, b: f32| {
        let span = (b * pixels_per_point).round() - (a * pixels_per_point).round();
        span.max(1.0) as u32
    };
    (px(rect.min.x, rect.max.x), px(rect.min.y, rect.max.y))
}

impl FlatPipelines {
    /// Pipelines for egui's pass into `format`: one sample per pixel and no depth buffer, as
    /// the player's window and its tests configure egui-wgpu.
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("flat.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("flat.wgsl").into()),
        });
        let image_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("flat image"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let pipeline = |label: &str,
                        layouts: &[Option<&wgpu::BindGroupLayout>],
                        entry: &str,
                        blend: wgpu::BlendState| {
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: layouts,
                immediate_size: 0,
            });
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_flat"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: Some(blend),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let constant = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Constant,
            dst_factor: wgpu::BlendFactor::Zero,
            operation: wgpu::BlendOperation::Add,
        };
        let fill = pipeline(
            "flat fill",
            &[],
            "fs_fill",
            wgpu::BlendState {
                color: constant,
                alpha: constant,
            },
        );
        // egui-wgpu's blending of premultiplied colours.
        let egui_blend = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
        };
        let copy_entry = if format.is_srgb() {
            "fs_copy_linear"
        } else {
            "fs_copy_gamma"
        };
        let copy = pipeline("flat image", &[Some(&image_layout)], copy_entry, egui_blend);
        Self {
            fill,
            copy,
            image_layout,
        }
    }
}

impl CallbackTrait for FlatPaint {
    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        // Installed by `FlatPainter::new`, the only maker of these callbacks.
        let Some(pipelines) = resources.get::<FlatPipelines>() else {
            return;
        };
        match self {
            FlatPaint::Fill(color) => {
                render_pass.set_pipeline(&pipelines.fill);
                render_pass.set_blend_constant(*color);
            }
            FlatPaint::Image(group) => {
                render_pass.set_pipeline(&pipelines.copy);
                render_pass.set_bind_group(0, group, &[]);
            }
        }
        render_pass.draw(0..3, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use egui_kittest::Harness;
    use egui_kittest::wgpu::{WgpuTestRenderer, create_render_state, default_wgpu_setup};

    use super::*;

    const SIZE: [f32; 2] = [96.0, 64.0];

    /// `paint` run in a window of [`SIZE`] points drawn by egui-wgpu on the test adapter.
    fn render(mut paint: impl FnMut(&mut egui::Ui, &RenderState) + 'static) -> image::RgbaImage {
        let state = create_render_state(
            default_wgpu_setup(),
            egui_wgpu::RendererOptions::PREDICTABLE,
        );
        let in_ui = state.clone();
        let mut harness = Harness::builder()
            .with_size(SIZE)
            .renderer(WgpuTestRenderer::from_render_state(state.clone()))
            .build_ui(move |ui| paint(ui, &in_ui));
        harness.run();
        harness.render().expect("the test adapter renders")
    }

    fn rect(x: f32, y: f32, w: f32, h: f32) -> egui::Rect {
        egui::Rect::from_min_size(egui::pos2(x, y), egui::vec2(w, h))
    }

    #[test]
    fn a_flat_fill_paints_the_pixels_egui_paints() {
        let colors = [
            egui::Color32::from_gray(27),
            egui::Color32::from_gray(10),
            egui::Color32::from_rgb(90, 150, 200),
            egui::Color32::from_rgb(255, 1, 128),
        ];
        let image = render(move |ui, state| {
            let flat = FlatPainter::new(state);
            for (i, &c) in colors.iter().enumerate() {
                let y = 16.0 * i as f32;
                ui.painter().rect_filled(rect(0.0, y, 48.0, 16.0), 0.0, c);
                ui.painter().add(flat.fill(rect(48.0, y, 48.0, 16.0), c));
            }
        });
        for (i, c) in colors.iter().enumerate() {
            for y in 16 * i as u32..16 * (i as u32 + 1) {
                for x in 0..96 {
                    assert_eq!(
                        image.get_pixel(x, y).0,
                        c.to_array(),
                        "colour {i} at ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_flat_image_is_copied_one_to_one_and_blended_as_egui_blends() {
        let (w, h) = (37u32, 23u32);
        // An opaque pattern, and one premultiplied half-transparent row.
        let texel = |x: u32, y: u32| -> [u8; 4] {
            if y == h - 1 {
                [60, 30, 0, 128]
            } else {
                [(7 * x) as u8, (11 * y) as u8, (x * y) as u8, 255]
            }
        };
        let bytes: Vec<u8> = (0..h)
            .flat_map(|y| (0..w).flat_map(move |x| texel(x, y)))
            .collect();
        let under = egui::Color32::from_gray(100);
        let image = render(move |ui, state| {
            let flat = FlatPainter::new(state);
            let texture = state.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("pattern"),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            state.queue.write_texture(
                texture.as_image_copy(),
                &bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(4 * w),
                    rows_per_image: Some(h),
                },
                texture.size(),
            );
            let view = texture.create_view(&Default::default());
            let image = flat.prepare_image(&state.device, &view);
            let at = rect(5.0, 7.0, w as f32, h as f32);
            assert_eq!(pixel_size(at, 1.0), (w, h));
            ui.painter().add(flat.fill(at, under));
            ui.painter().add(flat.image(at, &image));
        });
        for y in 0..h {
            for x in 0..w {
                let got = image.get_pixel(x + 5, y + 7).0;
                let want = if y == h - 1 {
                    // egui's blend: src + dst · (1 − src alpha).
                    let [r, g, b, a] = texel(x, y);
                    let keep = 1.0 - f32::from(a) / 255.0;
                    let over = |s: u8| (f32::from(s) + 100.0 * keep).round() as u8;
                    [over(r), over(g), over(b), 255]
                } else {
                    texel(x, y)
                };
                for (c, (g, w)) in got.iter().zip(want).enumerate() {
                    assert!(
                        g.abs_diff(w) <= 1,
                        "({x}, {y}) channel {c}: {got:?}, expected {want:?}"
                    );
                }
            }
        }
    }
}
