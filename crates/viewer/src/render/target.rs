//! Offscreen render targets: a colour texture (plus a multisampled one when the renderer
//! multisamples), a depth texture, the background painted once for single-sample targets, and
//! reading the colour back as an image.

use std::sync::Mutex;

use super::{Background, COLOR_FORMAT, DEPTH_FORMAT, RenderError};

/// [`COLOR_FORMAT`]'s bytes read without sRGB decoding.
const ENCODED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Colour and depth textures to draw a frame into.
pub struct OffscreenTarget {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    encoded_view: wgpu::TextureView,
    multisampled: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    backdrop: Option<BackdropCache>,
    width: u32,
    height: u32,
}

/// A single-sample target's background, painted into a texture of its own when the background
/// changes and copied under every frame: a copy costs a software rasterizer (lavapipe) a fraction
/// of shading every pixel of the gradient each frame.
pub(super) struct BackdropCache {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    painted: Mutex<Option<Background>>,
}

impl BackdropCache {
    /// The texture the background is painted into.
    pub(super) fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Records that `background` is (about to be) painted, and says whether it had to be: false
    /// when the texture holds it already. The caller records the painting into commands it
    /// submits.
    pub(super) fn mark_painted(&self, background: Background) -> bool {
        // A poisoned lock only means another thread panicked mid-update: repaint to be sure.
        let mut painted = self
            .painted
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let stale = *painted != Some(background);
        *painted = Some(background);
        stale
    }
}

impl OffscreenTarget {
    /// A `width × height` target for a renderer with `sample_count` samples per pixel. Its colour
    /// texture can be sampled (the app shows it) and copied (read back).
    pub fn new(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        sample_count: u32,
    ) -> Result<Self, RenderError> {
        let max = device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label: &str, format, samples, usage, view_formats| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats,
            })
        };
        let color = texture(
            "colour",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
            &[ENCODED_FORMAT],
        );
        let encoded_view = color.create_view(&wgpu::TextureViewDescriptor {
            format: Some(ENCODED_FORMAT),
            ..Default::default()
        });
        let multisampled = (sample_count > 1).then(|| {
            texture(
                "colour (multisampled)",
                COLOR_FORMAT,
                sample_count,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
                &[],
            )
            .create_view(&Default::default())
        });
        let depth = texture(
            "depth",
            DEPTH_FORMAT,
            sample_count,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            &[],
        );
        let backdrop = (sample_count == 1).then(|| {
            let texture = texture(
                "background",
                COLOR_FORMAT,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                &[],
            );
            BackdropCache {
                view: texture.create_view(&Default::default()),
                texture,
                painted: Mutex::new(None),
            }
        });
        Ok(Self {
            color_view: color.create_view(&Default::default()),
            encoded_view,
            color,
            multisampled,
            depth_view: depth.create_view(&Default::default()),
            backdrop,
            width,
            height,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The colour texture seen as plain (not sRGB-decoding) 8-bit values: what the player window
    /// copies, since egui blends in gamma space and expects `Rgba8Unorm` textures.
    pub fn encoded_view(&self) -> &wgpu::TextureView {
        &self.encoded_view
    }

    /// The view to draw into and, when multisampling, the view to resolve into.
    pub(super) fn attachment(&self) -> (&wgpu::TextureView, Option<&wgpu::TextureView>) {
        match &self.multisampled {
            Some(ms) => (ms, Some(&self.color_view)),
            None => (&self.color_view, None),
        }
    }

    pub(super) fn depth_view(&self) -> &wgpu::TextureView {
        &self.depth_view
    }

    /// The painted background of a single-sample target (none when multisampling).
    pub(super) fn backdrop(&self) -> Option<&BackdropCache> {
        self.backdrop.as_ref()
    }

    /// Records a copy of the painted background over the colour texture into `encoder`.
    pub(super) fn copy_backdrop(&self, cache: &BackdropCache, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_texture(
            cache.texture.as_image_copy(),
            self.color.as_image_copy(),
            self.color.size(),
        );
    }

    /// Copies the colour texture into `encoder`'s commands for [`Readback::finish`].
    pub fn read_back(&self, device: &wgpu::Device, encoder: &mut wgpu::CommandEncoder) -> Readback {
        let row = self.width * 4;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: u64::from(padded) * u64::from(self.height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            self.color.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        Readback {
            buffer,
            width: self.width,
            height: self.height,
            padded_row: padded,
        }
    }
}

/// A copy of a target's colour, pending on the GPU.
pub struct Readback {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
    padded_row: u32,
}

impl Readback {
    /// Waits for the copy (after its commands were submitted) and returns the RGBA8 image
    /// (sRGB-encoded, straight alpha).
    pub fn finish(self, device: &wgpu::Device) -> Result<image::RgbaImage, RenderError> {
        let slice = self.buffer.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            // The receiver waits below; a closed channel only means the caller gave up.
            let _ = sender.send(result);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        receiver
            .recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let row = (self.width * 4) as usize;
        let mut pixels = Vec::with_capacity(row * self.height as usize);
        for chunk in data.chunks_exact(self.padded_row as usize) {
            pixels.extend_from_slice(&chunk[..row]);
        }
        drop(data);
        self.buffer.unmap();
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| RenderError::Readback("the image has the wrong size".into()))
    }
}
