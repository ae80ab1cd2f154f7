//! `facetalk-viewer bench`: frames per second of the renderer at a given size, for a still face
//! (GPU only), an animated face (posing, normals and upload every frame, as the player does) and
//! the headless export path (plus reading every frame back), each against the 60 fps target;
//! then the whole player window (interface, 3D view and egui's drawing), with where its frame
//! time goes.

use std::time::{Duration, Instant};

use crate::app::{AppOptions, Side, ViewerApp, fit_to_adapter};
use crate::clip::Clip;
use crate::headless::{Headless, HeadlessError};
use crate::recent::RecentFiles;
use crate::render::{RenderError, RenderSettings};
use crate::speech::ModelChoice;
use crate::stage::Stage;

/// The frame rate the player aims for.
pub const TARGET_FPS: f64 = 60.0;

/// One measured case.
#[derive(Clone, Debug)]
pub struct BenchCase {
    /// What was measured.
    pub name: &'static str,
    /// Frames drawn.
    pub frames: usize,
    /// Wall time.
    pub elapsed: Duration,
    /// Of which posing the mesh on the CPU (blendshapes and normals) and writing it to the GPU's
    /// queue, where the case poses.
    pub posing: Duration,
}

impl BenchCase {
    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// Milliseconds per frame.
    pub fn ms_per_frame(&self) -> f64 {
        per_frame_ms(self.elapsed, self.frames)
    }

    /// Milliseconds per frame spent posing.
    pub fn posing_ms_per_frame(&self) -> f64 {
        per_frame_ms(self.posing, self.frames)
    }
}

fn per_frame_ms(time: Duration, frames: usize) -> f64 {
    1e3 * time.as_secs_f64() / frames.max(1) as f64
}

/// Measures the three cases at `width × height` with `settings`, `frames` frames each after a
/// few warm-up frames, animating with `clip`'s motion.
pub fn run_bench(
    headless: &Headless,
    clip: &Clip,
    settings: &RenderSettings,
    width: u32,
    height: u32,
    frames: usize,
) -> Result<Vec<BenchCase>, HeadlessError> {
    let device = &headless.gpu.device;
    let queue = &headless.gpu.queue;
    let target = headless.target(width, height)?;
    let mut stage = Stage::new(&headless.renderer, device, clip.rig.clone());
    let mut weights = Vec::new();
    let fps = f64::from(clip.rig_motion.fps);
    let duration = clip.duration_secs().max(1e-3);
    let mut pose = |stage: &mut Stage, k: usize| -> Result<Duration, HeadlessError> {
        clip.rig_motion
            .weights_at((k as f64 / fps) % duration, &mut weights);
        let start = Instant::now();
        stage.set_weights(queue, &weights)?;
        Ok(start.elapsed())
    };
    let warm_up = 5;
    let mut cases = Vec::new();

    pose(&mut stage, frames / 3)?;
    for _ in 0..warm_up {
        headless.draw(&[&stage], &target, settings, false)?;
    }
    let start = Instant::now();
    for _ in 0..frames {
        headless.draw(&[&stage], &target, settings, false)?;
    }
    cases.push(BenchCase {
        name: "still face (draw only)",
        frames,
        elapsed: start.elapsed(),
        posing: Duration::ZERO,
    });

    for (name, read) in [
        ("animated face (pose + normals + upload + draw)", false),
        ("export (animated + read back)", true),
    ] {
        let mut posing = Duration::ZERO;
        let start = Instant::now();
        for k in 0..frames {
            posing += pose(&mut stage, k)?;
            headless.draw(&[&stage], &target, settings, read)?;
        }
        cases.push(BenchCase {
            name,
            frames,
            elapsed: start.elapsed(),
            posing,
        });
    }
    Ok(cases)
}

/// The whole player window measured frame by frame: what eframe does each frame, without the
/// window system's presentation.
#[derive(Clone, Debug)]
pub struct PlayerBench {
    /// Frames drawn.
    pub frames: usize,
    /// Whether shapes were feathered (anti-aliased): not on a software rasterizer
    /// ([`fit_to_adapter`]).
    pub feathering: bool,
    /// The interface: egui's layout of every panel, in which the 3D view poses its face,
    /// uploads it and submits its drawing.
    pub interface: Duration,
    /// Tessellating the interface's shapes into triangles.
    pub tessellation: Duration,
    /// egui-wgpu's upload and drawing of the window, and waiting for the GPU to finish the frame
    /// (the 3D view's drawing included).
    pub drawing: Duration,
}

impl PlayerBench {
    /// Wall time of all frames.
    pub fn elapsed(&self) -> Duration {
        self.interface + self.tessellation + self.drawing
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.elapsed().as_secs_f64().max(1e-9)
    }

    /// Milliseconds per frame of `part` (one of the fields).
    pub fn ms_per_frame(&self, part: Duration) -> f64 {
        per_frame_ms(part, self.frames)
    }
}

/// Runs the player's interface on `clip` (paused and moved forward one motion frame per drawn
/// frame, so the face changes every frame) in a `width × height` window at one pixel per point
/// for `frames` frames after a few warm-up frames, drawing the window into an offscreen
/// texture through egui-wgpu on wgpu's default adapter.
pub fn run_player_bench(
    clip: Clip,
    width: u32,
    height: u32,
    frames: usize,
) -> Result<PlayerBench, RenderError> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let state = pollster::block_on(egui_wgpu::RenderState::create(
        &egui_wgpu::WgpuConfiguration::default(),
        &instance,
        None,
        egui_wgpu::RendererOptions::default(),
    ))
    .map_err(|e| RenderError::Device(e.to_string()))?;
    let window = state.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("player window"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: state.target_format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let window_view = window.create_view(&Default::default());
    let fps = f64::from(clip.rig_motion.fps);
    let duration = clip.duration_secs().max(1e-3);
    let mut app = ViewerApp::new(AppOptions {
        audio_output: false,
        recent: RecentFiles::default(),
        open: None,
        model: ModelChoice::Animator,
    });
    app.set_clip(clip, Side::Main);
    let ctx = egui::Context::default();
    fit_to_adapter(&ctx, &state);
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: [width, height],
        pixels_per_point: 1.0,
    };
    let warm_up = 5;
    let mut bench = PlayerBench {
        frames,
        feathering: ctx.tessellation_options(|o| o.feathering),
        interface: Duration::ZERO,
        tessellation: Duration::ZERO,
        drawing: Duration::ZERO,
    };
    for k in 0..warm_up + frames {
        if k == warm_up {
            bench.interface = Duration::ZERO;
            bench.tessellation = Duration::ZERO;
            bench.drawing = Duration::ZERO;
        }
        app.seek((k as f64 / fps) % duration);
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(width as f32, height as f32),
            )),
            time: Some(k as f64 / TARGET_FPS),
            ..Default::default()
        };
        let start = Instant::now();
        let mut output = ctx.run_ui(input, |ui| app.ui_main(ui, Some(&state)));
        let mut textures = std::mem::take(&mut output.textures_delta);
        let laid_out = Instant::now();
        let jobs = ctx.tessellate(output.shapes, output.pixels_per_point);
        let tessellated = Instant::now();
        draw_window(&state, &window_view, &screen, &jobs, &mut textures)?;
        bench.interface += laid_out - start;
        bench.tessellation += tessellated - laid_out;
        bench.drawing += tessellated.elapsed();
    }
    Ok(bench)
}

/// What eframe's painter does with a frame's output: applies the texture changes, uploads and
/// draws the triangles into `view`, submits and waits for the GPU, then frees the textures the
/// frame dropped.
fn draw_window(
    state: &egui_wgpu::RenderState,
    view: &wgpu::TextureView,
    screen: &egui_wgpu::ScreenDescriptor,
    jobs: &[egui::ClippedPrimitive],
    textures: &mut egui::TexturesDelta,
) -> Result<(), RenderError> {
    let (device, queue) = (&state.device, &state.queue);
    let mut renderer = state.renderer.write();
    for (id, deltas) in textures.set.drain() {
        for delta in &deltas {
            renderer.update_texture(device, queue, id, delta);
        }
    }
    let mut encoder = device.create_command_encoder(&Default::default());
    let callbacks = renderer.update_buffers(device, queue, &mut encoder, jobs, screen);
    {
        let mut pass = encoder
            .begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("player window"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            })
            .forget_lifetime();
        renderer.render(&mut pass, jobs, screen);
    }
    queue.submit(callbacks.into_iter().chain([encoder.finish()]));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| RenderError::Device(e.to_string()))?;
    for id in textures.free.drain() {
        renderer.free_texture(&id);
    }
    Ok(())
}
