//! The transport row (play/pause, frame steps, loop, speed, time) and the waveform with its
//! playhead, which scrubs when clicked or dragged.

use crate::transport::{SPEED_RANGE, Transport};
use crate::waveform::Waveform;

use super::Action;
use super::flat::FlatPainter;

/// Height of the waveform strip in points.
const WAVEFORM_HEIGHT: f32 = 56.0;

/// Play/pause, steps, loop, speed and the time.
pub fn transport_ui(
    ui: &mut egui::Ui,
    transport: &Transport,
    time: f64,
    actions: &mut Vec<Action>,
) {
    ui.horizontal(|ui| {
        if ui
            .button("|<")
            .on_hover_text("To the start (Home)")
            .clicked()
        {
            actions.push(Action::Seek(0.0));
        }
        if ui
            .button("< frame")
            .on_hover_text("One frame back (left arrow)")
            .clicked()
        {
            actions.push(Action::Step(-1));
        }
        let label = if transport.is_playing() {
            "Pause"
        } else {
            "Play"
        };
        if ui.button(label).on_hover_text("Space").clicked() {
            actions.push(Action::TogglePlay);
        }
        if ui
            .button("frame >")
            .on_hover_text("One frame on (right arrow)")
            .clicked()
        {
            actions.push(Action::Step(1));
        }
        let mut looping = transport.is_looping();
        if ui.checkbox(&mut looping, "Loop").changed() {
            actions.push(Action::SetLooping(looping));
        }
        let mut speed = transport.speed();
        let slider = egui::Slider::new(&mut speed, SPEED_RANGE.0..=SPEED_RANGE.1)
            .logarithmic(true)
            .text("speed")
            .fixed_decimals(2);
        if ui.add(slider).changed() {
            actions.push(Action::SetSpeed(speed));
        }
        ui.label(format!(
            "{} / {}",
            clock(time),
            clock(transport.duration_secs())
        ));
    });
}

/// The waveform's columns in `rect` as one mesh of bars a pixel wide (at least a pixel high),
/// one per pixel column: two triangles each, where a feathered line segment takes six.
fn columns_mesh(waveform: &Waveform, rect: egui::Rect, x_of: impl Fn(f64) -> f32) -> egui::Mesh {
    let color = egui::Color32::from_rgb(90, 150, 200);
    let mid = rect.center().y;
    let half = 0.5 * rect.height() - 2.0;
    let span = waveform.duration_secs / waveform.columns.len() as f64;
    let mut mesh = egui::Mesh::default();
    let mut last_x = f32::NEG_INFINITY;
    for (i, &(lo, hi)) in waveform.columns.iter().enumerate() {
        let x = x_of(i as f64 * span);
        if x - last_x < 1.0 {
            continue;
        }
        last_x = x;
        let (top, bottom) = (mid - hi * half, mid - lo * half);
        let pad = (1.0 - (bottom - top)).max(0.0) * 0.5;
        mesh.add_colored_rect(
            egui::Rect::from_min_max(
                egui::pos2(x - 0.5, top - pad),
                egui::pos2(x + 0.5, bottom + pad),
            ),
            color,
        );
    }
    mesh
}

/// `m:ss.cc`.
fn clock(secs: f64) -> String {
    let secs = secs.max(0.0);
    let minutes = (secs / 60.0).floor();
    format!("{}:{:05.2}", minutes as u64, secs - 60.0 * minutes)
}

/// The waveform (or an empty strip for a silent clip) with the playhead; clicking or dragging
/// seeks. Its background is painted by `flat` when there is one.
pub fn waveform_ui(
    ui: &mut egui::Ui,
    flat: Option<&FlatPainter>,
    waveform: Option<&Waveform>,
    time: f64,
    duration: f64,
    actions: &mut Vec<Action>,
) {
    let width = ui.available_width().max(16.0);
    let (rect, response) = ui.allocate_exact_size(
        egui::vec2(width, WAVEFORM_HEIGHT),
        egui::Sense::click_and_drag(),
    );
    let painter = ui.painter_at(rect);
    let background = egui::Color32::from_gray(22);
    match flat {
        Some(flat) => {
            painter.add(flat.fill(rect, background));
        }
        None => {
            painter.rect_filled(rect, 0.0, background);
        }
    }
    let duration = duration.max(1e-6);
    let x_of = |t: f64| rect.left() + (t / duration).clamp(0.0, 1.0) as f32 * rect.width();
    match waveform {
        Some(w) if !w.columns.is_empty() => {
            painter.add(columns_mesh(w, rect, x_of));
        }
        _ => {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no sound",
                egui::FontId::proportional(12.0),
                egui::Color32::from_gray(110),
            );
        }
    }
    let x = x_of(time);
    painter.vline(
        x,
        rect.y_range(),
        egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 190, 60)),
    );
    if (response.clicked() || response.dragged())
        && let Some(pos) = response.interact_pointer_pos()
    {
        let t = f64::from((pos.x - rect.left()) / rect.width().max(1.0)) * duration;
        actions.push(Action::Seek(t));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_format() {
        assert_eq!(clock(0.0), "0:00.00");
        assert_eq!(clock(75.5), "1:15.50");
    }

    #[test]
    fn the_waveform_is_one_bar_per_pixel_column_and_silence_stays_visible() {
        // 1,000 columns (half of them silent) over a strip 100 points wide.
        let waveform = Waveform {
            columns: (0..1000)
                .map(|i| if i < 500 { (0.0, 0.0) } else { (-0.5, 0.8) })
                .collect(),
            duration_secs: 2.0,
        };
        let rect = egui::Rect::from_min_size(egui::pos2(10.0, 20.0), egui::vec2(100.0, 56.0));
        let x_of = |t: f64| rect.left() + (t / 2.0) as f32 * rect.width();
        let mesh = columns_mesh(&waveform, rect, x_of);
        let bars: Vec<egui::Rect> = mesh
            .vertices
            .chunks(4)
            .map(|v| egui::Rect::from_points(&v.iter().map(|v| v.pos).collect::<Vec<_>>()))
            .collect();
        assert_eq!(mesh.indices.len(), 6 * bars.len());
        assert!((99..=101).contains(&bars.len()), "{} bars", bars.len());
        for bar in &bars {
            assert!((bar.width() - 1.0).abs() < 1e-4);
            assert!(bar.height() >= 1.0 - 1e-4, "{bar:?}");
            assert!(rect.expand(0.5).contains_rect(*bar), "{bar:?}");
        }
        let loud = bars.iter().filter(|b| b.height() > 30.0).count();
        assert!((49..=51).contains(&loud), "{loud} loud bars");
    }
}
