//! The player window (egui): menus, the 3D viewport, the timeline with the waveform, blendshape
//! curves, hand posing, and the speech panel. Work that takes time (decoding audio, running a
//! model) runs as a [`Job`] on a background thread while the UI shows its progress.
//!
//! UI code collects actions (`Action`) while drawing and applies them afterwards, so that drawing
//! never holds borrows of the state it changes.

mod browser;
mod curves;
mod flat;
mod pose_panel;
mod speech_panel;
mod timeline;
mod viewport;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::audio_out::AudioOutput;
use crate::clip::Clip;
use crate::job::{Job, Poll};
use crate::open::{Opened, default_rig, open_path};
use crate::recent::RecentFiles;
use crate::render::{Background, RenderSettings};
use crate::speech::{
    LoadedModel, ModelChoice, Source, SpeechSettings, animate_speech, default_model,
};
use crate::transport::Transport;
use crate::waveform::Waveform;

use browser::{Browse, FileBrowser};
use curves::CurveChoice;
use flat::FlatPainter;
use pose_panel::HandPose;
use viewport::Viewport;

/// Columns of the waveform overview.
const WAVEFORM_COLUMNS: usize = 2000;

/// What the player starts with.
pub struct AppOptions {
    /// Open the default audio device (off in tests: there may be none, and playback then runs
    /// on the wall clock).
    pub audio_output: bool,
    /// The recent-files list.
    pub recent: RecentFiles,
    /// A file to open at start.
    pub open: Option<PathBuf>,
    /// The speech model to start with.
    pub model: ModelChoice,
}

/// Which view a clip goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The main (left) view.
    Main,
    /// The comparison (right) view.
    Compare,
}

impl Side {
    fn index(self) -> usize {
        match self {
            Self::Main => 0,
            Self::Compare => 1,
        }
    }
}

/// Speech that was opened, kept to run again with other settings.
struct SpeechSource {
    path: PathBuf,
    audio: Arc<facetalk::audio::Audio>,
    timings: Option<PathBuf>,
}

/// A clip in a view, with its waveform.
pub(crate) struct Shown {
    clip: Clip,
    waveform: Option<Waveform>,
}

/// What a background job produced.
enum Outcome {
    Opened(Box<Opened>, Side, PathBuf),
    Animated(Vec<(Clip, Side)>),
    Model(Box<LoadedModel>),
}

/// Work for a background job.
type Work = Box<dyn FnOnce(&crate::job::Progress) -> Result<Outcome, String> + Send>;

/// Something the user asked for while the UI was drawn.
pub(crate) enum Action {
    Open(PathBuf, Side),
    Browse(Browse),
    LoadModel(PathBuf),
    UseBuiltInModel,
    UnloadModel,
    Animate,
    CloseCompare,
    TogglePlay,
    Seek(f64),
    Step(i64),
    SetSpeed(f64),
    SetLooping(bool),
    ResetCamera,
}

/// The player.
pub struct ViewerApp {
    audio: Result<AudioOutput, String>,
    recent: RecentFiles,
    shown: [Option<Shown>; 2],
    transport: Transport,
    model: Option<Arc<LoadedModel>>,
    speech: Option<SpeechSource>,
    speech_settings: SpeechSettings,
    compare_drivers: bool,
    job: Option<Job<Result<Outcome, String>>>,
    queued: VecDeque<(String, Work)>,
    render_settings: RenderSettings,
    side_by_side: bool,
    viewport: Option<Viewport>,
    /// The cheap painter of large flat areas, made on the first frame with a wgpu renderer.
    flat: Option<FlatPainter>,
    hand_pose: HandPose,
    curves: CurveChoice,
    browser: FileBrowser,
    status: String,
    actions: Vec<Action>,
}

impl ViewerApp {
    /// The player showing the built-in head at rest (then `options.open`, if given).
    pub fn new(options: AppOptions) -> Self {
        let audio = if options.audio_output {
            AudioOutput::open()
        } else {
            Err("audio output off; playing on the wall clock".into())
        };
        let mut app = Self {
            audio,
            recent: options.recent,
            shown: [None, None],
            transport: Transport::new(0.0, None),
            model: None,
            speech: None,
            speech_settings: SpeechSettings::default(),
            compare_drivers: false,
            job: None,
            queued: VecDeque::new(),
            render_settings: RenderSettings::default(),
            side_by_side: false,
            viewport: None,
            flat: None,
            hand_pose: HandPose::default(),
            curves: CurveChoice::default(),
            browser: FileBrowser::new(std::env::current_dir().unwrap_or_default()),
            status: String::new(),
            actions: Vec::new(),
        };
        match default_rig() {
            Ok(rig) => app.set_clip(Clip::rest("default head", rig), Side::Main),
            Err(e) => app.status = e.to_string(),
        }
        match options.model {
            ModelChoice::Dir(dir) => app.load_model(dir),
            ModelChoice::BuiltIn => app.use_built_in_model(),
            ModelChoice::Animator => {}
        }
        if let Some(path) = options.open {
            app.open(path, Side::Main);
        }
        app
    }

    /// The clip in the main view.
    pub fn clip(&self) -> Option<&Clip> {
        self.shown[0].as_ref().map(|s| &s.clip)
    }

    /// The status line (errors and notices).
    pub fn status(&self) -> &str {
        &self.status
    }

    /// Whether a background job is running.
    pub fn busy(&self) -> bool {
        self.job.is_some()
    }

    /// Shows `clip` in a view and restarts the transport paused at 0.
    pub fn set_clip(&mut self, clip: Clip, side: Side) {
        let waveform = clip
            .audio
            .as_ref()
            .map(|a| Waveform::new(&a.samples, a.sample_rate, WAVEFORM_COLUMNS));
        if side == Side::Main {
            self.hand_pose.reset(&clip.rig);
            self.curves.reset(&clip);
        } else {
            self.side_by_side = true;
        }
        if let Some(viewport) = &mut self.viewport {
            viewport.forget(side);
        }
        self.shown[side.index()] = Some(Shown { clip, waveform });
        self.restart_transport();
    }

    /// Blocks until the background job is done and applies its result (for tests and scripts).
    pub fn wait_for_job(&mut self) {
        while let Some(job) = self.job.take() {
            let result = job.wait();
            self.finish_job(result);
            self.start_queued();
        }
    }

    /// Moves the playhead (paused or playing).
    pub fn seek(&mut self, secs: f64) {
        self.transport.seek(secs, Instant::now());
    }

    /// Chooses the blendshape curves plotted (names of the main clip's channels).
    pub fn show_curves(&mut self, names: &[&str]) {
        self.curves.names = names.iter().map(|n| n.to_string()).collect();
    }

    fn restart_transport(&mut self) {
        let duration = self
            .shown
            .iter()
            .flatten()
            .map(|s| s.clip.duration_secs())
            .fold(0.0, f64::max);
        let voice = match (&self.audio, self.shown[0].as_ref()) {
            (Ok(output), Some(shown)) => shown
                .clip
                .audio
                .as_ref()
                .map(|audio| output.voice(Arc::clone(audio), duration)),
            _ => None,
        };
        let looping = self.transport.is_looping();
        let speed = self.transport.speed();
        self.transport = Transport::new(duration, voice);
        self.transport.set_looping(looping);
        self.transport.set_speed(speed, Instant::now());
    }

    /// Opens `path` in the background.
    pub fn open(&mut self, path: PathBuf, side: Side) {
        let shown = path.clone();
        self.start_job(format!("opening {}", shown.display()), move |progress| {
            progress.report("reading", 0.0);
            open_path(&path)
                .map(|opened| Outcome::Opened(Box::new(opened), side, path))
                .map_err(|e| e.to_string())
        });
    }

    /// Loads the built-in model (from memory, at once) and re-animates the opened speech with it.
    fn use_built_in_model(&mut self) {
        match default_model() {
            Ok(model) => self.set_model(Some(model)),
            Err(e) => self.status = format!("the built-in speech model is damaged: {e}"),
        }
    }

    /// Makes `model` the speech model (`None`: the phone-driven animator) and re-animates the
    /// opened speech.
    fn set_model(&mut self, model: Option<LoadedModel>) {
        self.speech_settings.model_style = model.as_ref().map_or(0, LoadedModel::default_style);
        self.model = model.map(Arc::new);
        if self.speech.is_some() {
            self.animate();
        }
    }

    fn load_model(&mut self, dir: PathBuf) {
        self.start_job(
            format!("loading model {}", dir.display()),
            move |progress| {
                progress.report("reading the weights", 0.0);
                LoadedModel::load(&dir)
                    .map(|model| Outcome::Model(Box::new(model)))
                    .map_err(|e| format!("{}: {e}", dir.display()))
            },
        );
    }

    /// Animates the opened speech: with the model if one is loaded, else with the phone-driven
    /// animator; with "compare" on and both available, both, side by side.
    fn animate(&mut self) {
        let Some(speech) = &self.speech else {
            self.status = "open an audio file first".into();
            return;
        };
        let main =
            match Source::choose(self.model.as_ref(), speech.timings.as_deref(), &speech.path) {
                Ok(driver) => driver,
                Err(e) => {
                    self.status = e.to_string();
                    return;
                }
            };
        let mut drivers = vec![(main, Side::Main)];
        if self.compare_drivers
            && matches!(drivers[0].0, Source::Model(_))
            && let Some(timings) = &speech.timings
        {
            drivers.push((Source::PhoneAnimator(timings.clone()), Side::Compare));
        }
        let path = speech.path.clone();
        let audio = Arc::clone(&speech.audio);
        let settings = self.speech_settings.clone();
        let title = drivers
            .iter()
            .map(|(d, _)| d.label())
            .collect::<Vec<_>>()
            .join(" and ");
        self.start_job(format!("animating with the {title}"), move |progress| {
            let mut clips = Vec::new();
            for (driver, side) in drivers {
                let clip = animate_speech(&path, Arc::clone(&audio), &driver, &settings, progress)
                    .map_err(|e| e.to_string())?;
                clips.push((clip, side));
            }
            Ok(Outcome::Animated(clips))
        });
    }

    /// Runs `work` in the background, after the running job if there is one.
    fn start_job(
        &mut self,
        title: String,
        work: impl FnOnce(&crate::job::Progress) -> Result<Outcome, String> + Send + 'static,
    ) {
        self.queued.push_back((title, Box::new(work)));
        self.start_queued();
    }

    fn start_queued(&mut self) {
        if self.job.is_none()
            && let Some((title, work)) = self.queued.pop_front()
        {
            self.job = Some(Job::spawn(title, work));
        }
    }

    fn poll_job(&mut self) {
        let Some(job) = &self.job else { return };
        match job.poll() {
            Poll::Running => {}
            Poll::Done(result) => {
                self.job = None;
                self.finish_job(Some(result));
            }
            Poll::Lost => {
                self.job = None;
                self.finish_job(None);
            }
        }
        self.start_queued();
    }

    fn finish_job(&mut self, result: Option<Result<Outcome, String>>) {
        match result {
            None => self.status = "the task failed unexpectedly".into(),
            Some(Err(e)) => self.status = e,
            Some(Ok(Outcome::Model(model))) => {
                self.status = format!(
                    "model `{}` loaded ({} styles)",
                    model.name,
                    model.styles().len()
                );
                self.set_model(Some(*model));
            }
            Some(Ok(Outcome::Opened(opened, side, path))) => {
                if let Err(e) = self.recent.add(&path) {
                    self.status = e;
                }
                match *opened {
                    Opened::Clip(clip) => {
                        self.status = clip.notes.join("; ");
                        self.set_clip(clip, side);
                    }
                    Opened::Speech {
                        path,
                        audio,
                        timings,
                    } => {
                        self.speech = Some(SpeechSource {
                            path,
                            audio: Arc::new(audio),
                            timings,
                        });
                        self.animate();
                    }
                }
            }
            Some(Ok(Outcome::Animated(clips))) => {
                self.status = clips
                    .iter()
                    .map(|(c, _)| format!("ran the {}", c.provenance.describe()))
                    .collect::<Vec<_>>()
                    .join("; ");
                for (clip, side) in clips {
                    self.set_clip(clip, side);
                }
            }
        }
    }

    fn apply_actions(&mut self) {
        let now = Instant::now();
        for action in std::mem::take(&mut self.actions) {
            match action {
                Action::Open(path, side) => self.open(path, side),
                Action::Browse(purpose) => self.browser.start(purpose),
                Action::LoadModel(dir) => self.load_model(dir),
                Action::UseBuiltInModel => self.use_built_in_model(),
                Action::UnloadModel => self.set_model(None),
                Action::Animate => self.animate(),
                Action::CloseCompare => {
                    self.shown[1] = None;
                    self.side_by_side = false;
                    if let Some(v) = &mut self.viewport {
                        v.forget(Side::Compare);
                    }
                    self.restart_transport();
                }
                Action::TogglePlay => self.transport.toggle(now),
                Action::Seek(t) => self.transport.seek(t, now),
                Action::Step(frames) => {
                    let fps = self.shown[0]
                        .as_ref()
                        .map_or(30.0, |s| s.clip.rig_motion.fps);
                    self.transport.step(frames, fps, now);
                }
                Action::SetSpeed(speed) => self.transport.set_speed(speed, now),
                Action::SetLooping(on) => self.transport.set_looping(on),
                Action::ResetCamera => {
                    if let Some(v) = &mut self.viewport {
                        v.reset_camera();
                    }
                }
            }
        }
    }

    fn keyboard(&mut self, ui: &egui::Ui) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        ui.input(|i| {
            if i.key_pressed(egui::Key::Space) {
                self.actions.push(Action::TogglePlay);
            }
            if i.key_pressed(egui::Key::ArrowRight) {
                self.actions.push(Action::Step(1));
            }
            if i.key_pressed(egui::Key::ArrowLeft) {
                self.actions.push(Action::Step(-1));
            }
            if i.key_pressed(egui::Key::Home) {
                self.actions.push(Action::Seek(0.0));
            }
        });
    }

    fn dropped_files(&mut self, ui: &egui::Ui) {
        let dropped: Vec<PathBuf> = ui.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        for (i, path) in dropped.into_iter().take(2).enumerate() {
            let side = if i == 0 { Side::Main } else { Side::Compare };
            if is_model_dir(&path) {
                self.actions.push(Action::LoadModel(path));
            } else {
                self.actions.push(Action::Open(path, side));
            }
        }
    }

    /// Draws the whole window into `ui`; the 3D view needs `render_state` (eframe's or a test
    /// harness's wgpu state) and says so when there is none.
    pub fn ui_main(&mut self, ui: &mut egui::Ui, render_state: Option<&egui_wgpu::RenderState>) {
        self.poll_job();
        self.keyboard(ui);
        self.dropped_files(ui);
        let now = Instant::now();
        let time = self.transport.time(now);

        // With a wgpu renderer, the window's background is one flat fill under panels that have
        // none of their own (the same pixels at a fraction of egui-wgpu's cost per pixel on a
        // software rasterizer; `flat`).
        let flat = render_state.map(|rs| {
            self.flat
                .get_or_insert_with(|| FlatPainter::new(rs))
                .clone()
        });
        let mut panel_frame = egui::Frame::side_top_panel(ui.style());
        if let Some(flat) = &flat {
            ui.painter()
                .add(flat.fill(ui.max_rect(), ui.visuals().panel_fill));
            panel_frame = panel_frame.fill(egui::Color32::TRANSPARENT);
        }

        egui::Panel::top("menu").frame(panel_frame).show(ui, |ui| {
            egui::MenuBar::new().ui(ui, |ui| self.menus_ui(ui));
        });
        egui::Panel::bottom("status")
            .frame(panel_frame)
            .show(ui, |ui| self.status_ui(ui));
        egui::Panel::bottom("timeline")
            .frame(panel_frame)
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| {
                timeline::transport_ui(ui, &self.transport, time, &mut self.actions);
                let main = self.shown[0].as_ref();
                timeline::waveform_ui(
                    ui,
                    flat.as_ref(),
                    main.and_then(|s| s.waveform.as_ref()),
                    time,
                    self.transport.duration_secs(),
                    &mut self.actions,
                );
                if let Some(shown) = main {
                    let compare = self.shown[1].as_ref().map(|s| &s.clip);
                    self.curves.ui(
                        ui,
                        flat.as_ref(),
                        &shown.clip,
                        compare,
                        time,
                        &mut self.actions,
                    );
                }
            });
        egui::Panel::left("side")
            .frame(panel_frame)
            .resizable(true)
            .default_size(290.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| match render_state.zip(flat) {
            Some((rs, flat)) => {
                let viewport = self.viewport.get_or_insert_with(|| Viewport::new(rs, flat));
                let shown: Vec<&Clip> = self
                    .shown
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i == 0 || self.side_by_side)
                    .filter_map(|(_, s)| s.as_ref().map(|s| &s.clip))
                    .collect();
                let hand = self
                    .hand_pose
                    .enabled
                    .then_some(self.hand_pose.weights.as_slice());
                if let Err(e) = viewport.ui(ui, rs, &shown, hand, time, &self.render_settings) {
                    self.status = e;
                }
            }
            None => {
                ui.centered_and_justified(|ui| {
                    ui.label("The 3D view needs the wgpu renderer.");
                });
            }
        });
        self.browser.ui(ui.ctx(), &mut self.actions);
        self.apply_actions();
        if self.transport.is_playing() || self.job.is_some() {
            ui.ctx().request_repaint();
        }
    }

    fn menus_ui(&mut self, ui: &mut egui::Ui) {
        ui.menu_button("File", |ui| {
            if ui.button("Open...").clicked() {
                self.actions.push(Action::Browse(Browse::Clip(Side::Main)));
                ui.close();
            }
            if ui.button("Open in the right view...").clicked() {
                self.actions
                    .push(Action::Browse(Browse::Clip(Side::Compare)));
                ui.close();
            }
            ui.menu_button("Recent", |ui| {
                if self.recent.paths().is_empty() {
                    ui.label("(none yet)");
                }
                for path in self.recent.paths() {
                    if ui.button(path.display().to_string()).clicked() {
                        self.actions.push(Action::Open(path.clone(), Side::Main));
                        ui.close();
                    }
                }
            });
            if self.shown[1].is_some() && ui.button("Close the right view").clicked() {
                self.actions.push(Action::CloseCompare);
                ui.close();
            }
        });
        ui.menu_button("Model", |ui| {
            if ui.button("Open model...").clicked() {
                self.actions.push(Action::Browse(Browse::Model));
                ui.close();
            }
            if ui.button("Use the built-in model").clicked() {
                self.actions.push(Action::UseBuiltInModel);
                ui.close();
            }
            if ui
                .button("No model: the phone-driven animator")
                .on_hover_text("animates audio from phone timings (STEM.tsv) beside it")
                .clicked()
            {
                self.actions.push(Action::UnloadModel);
                ui.close();
            }
            ui.label(match &self.model {
                Some(m) => format!("loaded: {}", m.name),
                None => "no speech model loaded".into(),
            });
        });
        ui.menu_button("View", |ui| {
            ui.checkbox(&mut self.render_settings.wireframe, "Wireframe");
            ui.add_enabled(
                self.shown[1].is_some(),
                egui::Checkbox::new(&mut self.side_by_side, "Side by side"),
            );
            ui.menu_button("Background", |ui| {
                for b in Background::ALL {
                    ui.radio_value(&mut self.render_settings.background, b, b.name());
                }
            });
            if ui.button("Reset camera").clicked() {
                self.actions.push(Action::ResetCamera);
                ui.close();
            }
        });
    }

    fn status_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            match &self.audio {
                Ok(_) if self.transport.audio_clocked() => ui.label("clocked by the audio output"),
                Ok(_) => ui.label("wall clock (no sound in this clip)"),
                Err(e) => ui.label(e.as_str()),
            };
            ui.separator();
            ui.label(self.status.as_str());
        });
    }

    fn side_ui(&mut self, ui: &mut egui::Ui) {
        for (i, shown) in self.shown.iter().enumerate() {
            let Some(shown) = shown else { continue };
            let clip = &shown.clip;
            let title = if i == 0 { "Clip" } else { "Right view" };
            ui.heading(title);
            ui.label(egui::RichText::new(&clip.name).strong());
            ui.label(clip.provenance.describe());
            ui.label(format!(
                "{} frames at {} fps, {:.2} s; {} vertices, {} blendshapes",
                clip.motion.frames.len(),
                clip.motion.fps,
                clip.duration_secs(),
                clip.rig.mesh.vertex_count(),
                clip.rig.targets.len()
            ));
            if let Some(path) = &clip.audio_path {
                ui.label(format!("sound: {}", crate::open::file_name(path)))
                    .on_hover_text(path.display().to_string());
            }
            for note in &clip.notes {
                ui.label(egui::RichText::new(note).italics());
            }
            ui.separator();
        }
        speech_panel::ui(
            ui,
            self.speech
                .as_ref()
                .map(|s| (s.path.as_path(), s.timings.as_deref())),
            self.model.as_deref(),
            &mut self.speech_settings,
            &mut self.compare_drivers,
            self.job.as_ref(),
            &mut self.actions,
        );
        ui.separator();
        if let Some(shown) = &self.shown[0] {
            self.hand_pose.ui(ui, &shown.clip.rig);
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let render_state = frame.wgpu_render_state().cloned();
        self.ui_main(ui, render_state.as_ref());
    }
}

/// Fits egui's drawing to the window's adapter: on a software rasterizer (lavapipe) shapes are
/// tessellated without feathering, the one-pixel anti-aliased rim that triples their triangles
/// and the pixels egui-wgpu shades for them (text is drawn from its glyph atlas either way), as
/// the 3D view draws one sample per pixel there.
pub fn fit_to_adapter(ctx: &egui::Context, render_state: &egui_wgpu::RenderState) {
    let feathering = feathering(render_state.adapter.get_info().device_type);
    ctx.tessellation_options_mut(|o| o.feathering = feathering);
}

/// Whether shapes are feathered on an adapter of `device_type`.
fn feathering(device_type: wgpu::DeviceType) -> bool {
    device_type != wgpu::DeviceType::Cpu
}

/// Whether `path` is a speech model directory.
pub fn is_model_dir(path: &Path) -> bool {
    path.join("model.json").is_file()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn software_rasterizers_draw_shapes_without_feathering() {
        assert!(!feathering(wgpu::DeviceType::Cpu));
        for gpu in [
            wgpu::DeviceType::DiscreteGpu,
            wgpu::DeviceType::IntegratedGpu,
            wgpu::DeviceType::VirtualGpu,
            wgpu::DeviceType::Other,
        ] {
            assert!(feathering(gpu));
        }
    }
}
