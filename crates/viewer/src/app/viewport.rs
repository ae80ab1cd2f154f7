//! The 3D view: the clips' stages drawn by the face renderer into an offscreen texture that the
//! window copies in (`flat`), with orbit (left drag), pan (right or middle drag, or shift + left
//! drag), zoom (scroll) and back to the front view (double click).

use std::sync::Arc;

use crate::clip::Clip;
use crate::render::{FaceRenderer, OffscreenTarget, OrbitCamera, RenderSettings};
use crate::stage::{Stage, framing_camera, side_by_side};

use super::Side;
use super::flat::{FlatImage, FlatPainter, pixel_size};

/// Radians of orbit per point dragged.
const ORBIT_PER_POINT: f32 = 0.008;
/// Samples per pixel in the window on a GPU (the headless renderer and the tests use 1).
const WINDOW_SAMPLES: u32 = 4;

/// Samples per pixel for the window's adapter: [`WINDOW_SAMPLES`] on a GPU, 1 on a software
/// rasterizer (lavapipe), where four samples cost four times the shading (1280×720: 47–56 ms a
/// frame against 11–14 ms) and single-sample targets copy their background instead of shading it.
fn window_samples(device_type: wgpu::DeviceType) -> u32 {
    if device_type == wgpu::DeviceType::Cpu {
        1
    } else {
        WINDOW_SAMPLES
    }
}

/// GPU state of the 3D view.
pub struct Viewport {
    renderer: FaceRenderer,
    target: Option<OffscreenTarget>,
    flat: FlatPainter,
    /// The target's colour texture, as the window copies it.
    image: Option<FlatImage>,
    stages: [Option<Stage>; 2],
    camera: Option<OrbitCamera>,
    weights: Vec<f32>,
}

impl Viewport {
    /// Pipelines on the window's device; `flat` copies the view into the window.
    pub fn new(render_state: &egui_wgpu::RenderState, flat: FlatPainter) -> Self {
        Self {
            renderer: FaceRenderer::new(
                &render_state.device,
                window_samples(render_state.adapter.get_info().device_type),
            ),
            target: None,
            flat,
            image: None,
            stages: [None, None],
            camera: None,
            weights: Vec::new(),
        }
    }

    /// Drops the stage of `side` (its clip changed).
    pub fn forget(&mut self, side: Side) {
        self.stages[side.index()] = None;
        if side == Side::Main {
            self.camera = None;
        }
    }

    /// Frames the main face again.
    pub fn reset_camera(&mut self) {
        self.camera = None;
    }

    /// Draws `clips` side by side at `time_secs` (the main clip posed by `hand` when given) and
    /// handles the camera input.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        render_state: &egui_wgpu::RenderState,
        clips: &[&Clip],
        hand: Option<&[f32]>,
        time_secs: f64,
        settings: &RenderSettings,
    ) -> Result<(), String> {
        let size = ui.available_size().max(egui::vec2(16.0, 16.0));
        let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        let device = &render_state.device;
        let queue = &render_state.queue;
        for (slot, clip) in self.stages.iter_mut().zip(clips) {
            if slot
                .as_ref()
                .is_none_or(|s| !Arc::ptr_eq(s.rig(), &clip.rig))
            {
                *slot = Some(Stage::new(&self.renderer, device, Arc::clone(&clip.rig)));
            }
        }
        let Some(main) = &self.stages[0] else {
            return Ok(());
        };
        let camera = self
            .camera
            .get_or_insert_with(|| framing_camera(main.rig()));
        steer(camera, &response, ui);

        let (width, height) = pixel_size(rect, ui.ctx().pixels_per_point());
        if self
            .target
            .as_ref()
            .is_none_or(|t| t.width() != width || t.height() != height)
        {
            let target = OffscreenTarget::new(device, width, height, self.renderer.sample_count())
                .map_err(|e| e.to_string())?;
            self.image = Some(self.flat.prepare_image(device, target.encoded_view()));
            self.target = Some(target);
        }

        let camera = *camera;
        for (i, (stage, clip)) in self.stages.iter_mut().zip(clips).enumerate() {
            let Some(stage) = stage else { continue };
            match hand {
                Some(hand) if i == 0 => {
                    self.weights.clear();
                    self.weights.extend_from_slice(hand);
                }
                _ => clip.rig_motion.weights_at(time_secs, &mut self.weights),
            }
            stage
                .set_weights(queue, &self.weights)
                .map_err(|e| e.to_string())?;
            stage.camera = camera;
        }
        let Some(target) = &self.target else {
            return Ok(());
        };
        let count = clips.len().min(2) as u32;
        let stages = self.stages.iter().take(count as usize).flatten();
        let slots = side_by_side(stages, width, height, count);
        let mut encoder = device.create_command_encoder(&Default::default());
        self.renderer
            .render(queue, &mut encoder, target, &slots, settings);
        queue.submit([encoder.finish()]);
        if let Some(image) = &self.image {
            ui.painter().add(self.flat.image(rect, image));
        }
        if count == 2 {
            let x = rect.center().x;
            ui.painter().vline(
                x,
                rect.y_range(),
                egui::Stroke::new(1.0, egui::Color32::from_gray(60)),
            );
            for (i, clip) in clips.iter().take(2).enumerate() {
                let corner = if i == 0 {
                    rect.left_top() + egui::vec2(8.0, 6.0)
                } else {
                    egui::pos2(x + 8.0, rect.top() + 6.0)
                };
                ui.painter().text(
                    corner,
                    egui::Align2::LEFT_TOP,
                    clip.provenance.describe(),
                    egui::FontId::proportional(12.0),
                    egui::Color32::from_gray(200),
                );
            }
        }
        Ok(())
    }
}

/// Orbit, pan and zoom from the pointer.
fn steer(camera: &mut OrbitCamera, response: &egui::Response, ui: &egui::Ui) {
    let delta = response.drag_delta();
    let height = response.rect.height().max(1.0);
    let shift = ui.input(|i| i.modifiers.shift);
    if response.dragged_by(egui::PointerButton::Primary) && !shift {
        camera.orbit(-delta.x * ORBIT_PER_POINT, delta.y * ORBIT_PER_POINT);
    } else if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
        || (response.dragged_by(egui::PointerButton::Primary) && shift)
    {
        camera.pan(-delta.x / height, delta.y / height);
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            camera.zoom((-scroll * 0.002).exp());
        }
    }
    if response.double_clicked() {
        camera.yaw = 0.0;
        camera.pitch = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn software_rasterizers_draw_one_sample_per_pixel() {
        assert_eq!(window_samples(wgpu::DeviceType::Cpu), 1);
        for gpu in [
            wgpu::DeviceType::DiscreteGpu,
            wgpu::DeviceType::IntegratedGpu,
            wgpu::DeviceType::VirtualGpu,
        ] {
            assert_eq!(window_samples(gpu), WINDOW_SAMPLES);
        }
    }
}
