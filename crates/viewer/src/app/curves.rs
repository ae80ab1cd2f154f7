//! Curves of chosen blendshapes over time (egui_plot), with the playhead; clicking the plot
//! seeks. The comparison clip's curves, when shown, are dashed.

use egui_plot::{Legend, Line, LineStyle, Plot, PlotPoints, VLine};

use crate::clip::Clip;

use super::Action;
use super::flat::FlatPainter;

/// Channels plotted for a new clip, when it has them.
const DEFAULT_CURVES: [&str; 3] = ["jawOpen", "mouthClose", "eyeBlinkLeft"];

/// Which channels are plotted.
#[derive(Default)]
pub struct CurveChoice {
    /// Names of the plotted channels.
    pub names: Vec<String>,
}

impl CurveChoice {
    /// The default channels of `clip` that it has.
    pub fn reset(&mut self, clip: &Clip) {
        self.names = DEFAULT_CURVES
            .iter()
            .filter(|n| clip.motion.names.iter().any(|m| m.eq_ignore_ascii_case(n)))
            .map(|n| n.to_string())
            .collect();
    }

    /// The channel picker and the plot.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        flat: Option<&FlatPainter>,
        clip: &Clip,
        compare: Option<&Clip>,
        time: f64,
        actions: &mut Vec<Action>,
    ) {
        ui.horizontal(|ui| {
            egui::ComboBox::from_label("curves")
                .selected_text(format!("{} chosen", self.names.len()))
                .height(400.0)
                .show_ui(ui, |ui| {
                    for name in &clip.motion.names {
                        let mut on = self.names.contains(name);
                        if ui.checkbox(&mut on, name.as_str()).changed() {
                            if on {
                                self.names.push(name.clone());
                            } else {
                                self.names.retain(|n| n != name);
                            }
                        }
                    }
                });
            if ui.button("Clear").clicked() {
                self.names.clear();
            }
        });
        let series = |clip: &Clip, name: &str| -> Option<Vec<[f64; 2]>> {
            let c = clip
                .motion
                .names
                .iter()
                .position(|n| n.eq_ignore_ascii_case(name))?;
            let fps = f64::from(clip.motion.fps);
            Some(
                clip.motion
                    .frames
                    .iter()
                    .enumerate()
                    .map(|(k, f)| [k as f64 / fps, f64::from(f[c])])
                    .collect(),
            )
        };
        // The plot's background, painted by `flat` when there is one; the plot's rectangle is
        // known once it is laid out, so its slot is taken before the plot paints.
        let background = ui.painter().add(egui::Shape::Noop);
        let response = Plot::new("curves")
            .show_background(flat.is_none())
            .legend(Legend::default())
            .include_y(0.0)
            .include_y(1.0)
            .allow_scroll(false)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_boxed_zoom(false)
            .x_axis_label("seconds")
            .show(ui, |plot| {
                for (i, name) in self.names.iter().enumerate() {
                    let color = palette(i);
                    if let Some(points) = series(clip, name) {
                        plot.line(Line::new(name.clone(), PlotPoints::new(points)).color(color));
                    }
                    if let Some(points) = compare.and_then(|c| series(c, name)) {
                        plot.line(
                            Line::new(format!("{name} (right)"), PlotPoints::new(points))
                                .color(color)
                                .style(LineStyle::dashed_dense()),
                        );
                    }
                }
                plot.vline(
                    VLine::new("playhead", time)
                        .color(egui::Color32::from_rgb(255, 190, 60))
                        .width(1.5),
                );
                plot.pointer_coordinate()
            });
        if let Some(flat) = flat {
            let rect = response.response.rect;
            let visuals = ui.visuals();
            ui.painter().set(
                background,
                egui::Shape::Vec(vec![
                    flat.fill(rect, visuals.extreme_bg_color),
                    egui::Shape::Rect(egui::epaint::RectShape::stroke(
                        rect,
                        2,
                        visuals.widgets.noninteractive.bg_stroke,
                        egui::StrokeKind::Inside,
                    )),
                ]),
            );
        }
        if response.response.clicked()
            && let Some(point) = response.inner
        {
            actions.push(Action::Seek(point.x.max(0.0)));
        }
    }
}

/// Distinct colours for the curves.
fn palette(i: usize) -> egui::Color32 {
    const COLORS: [egui::Color32; 6] = [
        egui::Color32::from_rgb(100, 180, 255),
        egui::Color32::from_rgb(255, 120, 100),
        egui::Color32::from_rgb(120, 220, 120),
        egui::Color32::from_rgb(230, 170, 255),
        egui::Color32::from_rgb(255, 220, 90),
        egui::Color32::from_rgb(90, 230, 220),
    ];
    COLORS[i % COLORS.len()]
}
