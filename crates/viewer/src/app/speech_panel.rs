//! The speech panel: which driver runs on the opened audio (the speech model, or the phone-driven
//! animator when no model is loaded), its style and intensity, a run button and the progress of
//! the running job.

use std::path::Path;

use facetalk::animator::STYLE_PRESETS;

use crate::job::Job;
use crate::open::file_name;
use crate::speech::{LoadedModel, SpeechSettings};

use super::{Action, Outcome};

/// Draws the panel.
pub fn ui(
    ui: &mut egui::Ui,
    speech: Option<(&Path, Option<&Path>)>,
    model: Option<&LoadedModel>,
    settings: &mut SpeechSettings,
    compare: &mut bool,
    job: Option<&Job<Result<Outcome, String>>>,
    actions: &mut Vec<Action>,
) {
    ui.heading("Speech");
    match model {
        Some(model) => {
            ui.label(format!("speech model: {}", model.name));
            let styles = model.styles();
            let current = styles
                .get(settings.model_style)
                .cloned()
                .unwrap_or_else(|| settings.model_style.to_string());
            egui::ComboBox::from_label("style")
                .selected_text(current)
                .show_ui(ui, |ui| {
                    for (i, name) in styles.iter().enumerate() {
                        ui.selectable_value(&mut settings.model_style, i, name.as_str());
                    }
                });
        }
        None => {
            ui.label("no speech model loaded (Model > Open model...)");
        }
    }
    egui::ComboBox::from_label("animator style")
        .selected_text(settings.animator_style.as_str())
        .show_ui(ui, |ui| {
            for preset in STYLE_PRESETS {
                ui.selectable_value(&mut settings.animator_style, preset.to_string(), preset);
            }
        });
    ui.add(egui::Slider::new(&mut settings.intensity, 0.05..=3.0).text("intensity"));
    ui.checkbox(compare, "Compare: model left, phone animator right");
    match speech {
        Some((path, timings)) => {
            ui.label(format!("audio: {}", file_name(path)))
                .on_hover_text(path.display().to_string());
            ui.label(match timings {
                Some(t) => format!("phone timings: {}", file_name(t)),
                None => "no phone timings beside it".into(),
            });
            let runs = match (model.is_some(), timings.is_some()) {
                (true, _) => "Run the speech model",
                (false, true) => "Run the phone-driven animator",
                (false, false) => "Run (needs a model or timings)",
            };
            if ui
                .add_enabled(job.is_none(), egui::Button::new(runs))
                .clicked()
            {
                actions.push(Action::Animate);
            }
        }
        None => {
            ui.label("Open an audio file to animate it.");
        }
    }
    if let Some(job) = job {
        ui.label(&job.title);
        let stage = job.progress.stage();
        let fraction = job.progress.fraction();
        ui.add(
            egui::ProgressBar::new(fraction)
                .show_percentage()
                .text(format!(
                    "{stage} ({:.1} s)",
                    job.started.elapsed().as_secs_f32()
                )),
        );
    }
}
