//! `facetalk-viewer`: the player window, and headless `render` and `bench` commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use facetalk_viewer::app::{AppOptions, ViewerApp, fit_to_adapter};
use facetalk_viewer::bench::{TARGET_FPS, run_bench, run_player_bench};
use facetalk_viewer::clip::Clip;
use facetalk_viewer::headless::{Headless, SequenceOptions, render_sequence, write_png};
use facetalk_viewer::job::Progress;
use facetalk_viewer::open::{Opened, default_rig, open_path};
use facetalk_viewer::recent::RecentFiles;
use facetalk_viewer::render::gpu::AdapterChoice;
use facetalk_viewer::render::{Background, RenderSettings};
use facetalk_viewer::speech::{
    LoadedModel, ModelChoice, Source, SpeechSettings, animate_speech, default_model,
};
use facetalk_viewer::stage::Stage;

/// The facetalk player: plays .glb animations, .json motions and speech in sync with the sound.
#[derive(Parser)]
#[command(name = "facetalk-viewer", version, about, long_about = None)]
struct Cli {
    /// A file to open: a .glb/.gltf animation, a .json motion, or audio to animate.
    #[arg(value_name = "FILE")]
    file: Option<PathBuf>,
    /// A speech model directory (model.json + model.safetensors) to animate audio with, instead
    /// of the built-in model.
    #[arg(long, value_name = "DIR", global = true)]
    model: Option<PathBuf>,
    /// Animate audio with the phone-driven animator on the timings beside it (STEM.tsv), not a
    /// speech model.
    #[arg(long, global = true, conflicts_with = "model")]
    animator: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Render a clip headless: DIR/frame_NNNNN.png, DIR/contact_sheet.png, and a video with
    /// --video (needs ffmpeg). Without IN, the built-in head (posed with --pose).
    Render {
        /// A .glb/.gltf animation, a .json motion or audio (animated by the built-in model, the
        /// --model DIR, or with --animator the phone timings STEM.tsv beside it).
        #[arg(value_name = "IN")]
        input: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Frame size, WIDTHxHEIGHT.
        #[arg(long, default_value = "640x640", value_parser = parse_size)]
        size: (u32, u32),
        /// Frames per second (default: the motion's rate).
        #[arg(long)]
        fps: Option<f32>,
        /// Also write this video (.mp4, .mov, .mkv) with the clip's sound.
        #[arg(long, value_name = "FILE")]
        video: Option<PathBuf>,
        /// A second clip shown to the right, side by side.
        #[arg(long, value_name = "IN2")]
        compare: Option<PathBuf>,
        /// Background: studio, dark, light, chroma, transparent.
        #[arg(long, default_value = "studio", value_parser = parse_background)]
        background: Background,
        /// Draw the triangle edges.
        #[arg(long)]
        wireframe: bool,
        /// Render one still of the head posed by NAME=WEIGHT pairs (e.g. jawOpen=1,mouthSmileLeft=0.5)
        /// instead of the clip's motion: DIR/pose.png.
        #[arg(long, value_name = "NAME=W,…")]
        pose: Option<String>,
        /// Samples per pixel (1, or 4 for multisampling).
        #[arg(long, default_value_t = 1, value_parser = parse_samples)]
        samples: u32,
    },
    /// Measure the renderer's frame rate headless (still, animated and export paths), then the
    /// whole player window's (interface, 3D view and drawing).
    Bench {
        /// Frame size, WIDTHxHEIGHT.
        #[arg(long, default_value = "1280x720", value_parser = parse_size)]
        size: (u32, u32),
        /// The player window's size for the last case, WIDTHxHEIGHT (its default size).
        #[arg(long, default_value = "1280x800", value_parser = parse_size)]
        window: (u32, u32),
        /// Frames per case.
        #[arg(long, default_value_t = 300)]
        frames: usize,
        /// Samples per pixel (1, or 4 for multisampling).
        #[arg(long, default_value_t = 1, value_parser = parse_samples)]
        samples: u32,
        /// Background: studio, dark, light, chroma, transparent.
        #[arg(long, default_value = "studio", value_parser = parse_background)]
        background: Background,
    },
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{text}`: expected WIDTHxHEIGHT, e.g. 640x640"))?;
    let parse = |s: &str| {
        s.parse::<u32>()
            .ok()
            .filter(|&v| (1..=8192).contains(&v))
            .ok_or_else(|| format!("`{text}`: sides must be whole numbers from 1 to 8192"))
    };
    Ok((parse(w)?, parse(h)?))
}

fn parse_background(text: &str) -> Result<Background, String> {
    Background::from_name(text).ok_or_else(|| {
        let names: Vec<&str> = Background::ALL.iter().map(|b| b.name()).collect();
        format!("`{text}`: use one of {}", names.join(", "))
    })
}

fn parse_samples(text: &str) -> Result<u32, String> {
    match text {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("`{text}`: use 1 or 4")),
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let model_choice = match (cli.model, cli.animator) {
        (Some(dir), _) => ModelChoice::Dir(dir),
        (None, true) => ModelChoice::Animator,
        (None, false) => ModelChoice::BuiltIn,
    };
    match cli.command {
        None => run_window(cli.file, model_choice),
        Some(Command::Render {
            input,
            out,
            size,
            fps,
            video,
            compare,
            background,
            wireframe,
            pose,
            samples,
        }) => {
            let settings = RenderSettings {
                background,
                wireframe,
            };
            let headless = Headless::new(AdapterChoice::Default, samples)?;
            eprintln!("rendering on {}", headless.gpu.describe());
            if let Some(pose) = pose {
                if input.is_some() || compare.is_some() || video.is_some() {
                    bail!(
                        "--pose renders the built-in head alone: leave out IN, --compare and --video"
                    );
                }
                return render_pose(&headless, &pose, &out, size, &settings);
            }
            let model = load_model(&model_choice)?;
            let clip = match &input {
                Some(path) => load_clip(path, model.as_ref())?,
                None => Clip::rest("default head", default_rig()?),
            };
            let compare = match &compare {
                Some(path) => Some(load_clip(path, model.as_ref())?),
                None => None,
            };
            let options = SequenceOptions {
                width: size.0,
                height: size.1,
                fps,
                out_dir: out,
                video,
                settings,
            };
            let report = render_sequence(
                &headless,
                &clip,
                compare.as_ref(),
                &options,
                &mut |done, total| {
                    if done == total || done % 30 == 0 {
                        eprint!("\rframe {done}/{total}");
                    }
                },
            )?;
            eprintln!();
            eprintln!(
                "wrote {} frames at {} fps to {} and {}",
                report.frames,
                report.fps,
                options.out_dir.display(),
                report.contact_sheet.display()
            );
            if let Some(video) = report.video {
                eprintln!("wrote {}", video.display());
            }
            Ok(())
        }
        Some(Command::Bench {
            size,
            window,
            frames,
            samples,
            background,
        }) => {
            let headless = Headless::new(AdapterChoice::Default, samples)?;
            let clip = sample_clip()?;
            println!(
                "facetalk-viewer bench: {}x{}, {samples} sample(s) per pixel, {} background, default head ({} vertices), motion of {}, {frames} frames per case",
                size.0,
                size.1,
                background.name(),
                clip.rig.mesh.vertex_count(),
                clip.name
            );
            println!("adapter: {}", headless.gpu.describe());
            let settings = RenderSettings {
                background,
                wireframe: false,
            };
            let line = |name: &str, fps: f64, ms: f64| {
                println!(
                    "{name:<48} {fps:>8.1} fps  {ms:>7.2} ms/frame  {:>5.2}× the {TARGET_FPS} fps target",
                    fps / TARGET_FPS
                );
            };
            for case in run_bench(&headless, &clip, &settings, size.0, size.1, frames.max(1))? {
                line(case.name, case.fps(), case.ms_per_frame());
                if !case.posing.is_zero() {
                    println!(
                        "  of which posing, normals and upload (CPU)   {:>7.2} ms/frame",
                        case.posing_ms_per_frame()
                    );
                }
            }
            drop(headless);
            let player = run_player_bench(clip, window.0, window.1, frames.max(1))?;
            line(
                &format!(
                    "player window {}x{} (studio background{})",
                    window.0,
                    window.1,
                    if player.feathering {
                        ""
                    } else {
                        ", shapes unfeathered"
                    }
                ),
                player.fps(),
                player.ms_per_frame(player.elapsed()),
            );
            for (part, time) in [
                (
                    "interface (layout; the 3D view posed, submitted)",
                    player.interface,
                ),
                ("tessellation", player.tessellation),
                ("drawing the window, waiting for the GPU", player.drawing),
            ] {
                println!("  {part:<50} {:>7.2} ms/frame", player.ms_per_frame(time));
            }
            Ok(())
        }
    }
}

fn run_window(file: Option<PathBuf>, model: ModelChoice) -> Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("facetalk player")
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
    let app_options = AppOptions {
        audio_output: true,
        recent: RecentFiles::load_default(),
        open: file,
        model,
    };
    eframe::run_native(
        "facetalk player",
        options,
        Box::new(move |cc| {
            if let Some(render_state) = &cc.wgpu_render_state {
                fit_to_adapter(&cc.egui_ctx, render_state);
            }
            Ok(Box::new(ViewerApp::new(app_options)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the player window: {e}"))
}

/// The model `choice` names (`None` for the phone-driven animator).
fn load_model(choice: &ModelChoice) -> Result<Option<Arc<LoadedModel>>> {
    let loaded = match choice {
        ModelChoice::Dir(dir) => Some(
            LoadedModel::load(dir)
                .with_context(|| format!("{}: cannot load the speech model", dir.display()))?,
        ),
        ModelChoice::BuiltIn => {
            Some(default_model().context("the built-in speech model is damaged")?)
        }
        ModelChoice::Animator => None,
    };
    Ok(loaded.map(Arc::new))
}

/// A clip from a file; audio is animated with `model`, else with the phone timings beside it.
fn load_clip(path: &Path, model: Option<&Arc<LoadedModel>>) -> Result<Clip> {
    match open_path(path)? {
        Opened::Clip(clip) => {
            for note in &clip.notes {
                eprintln!("{}: {note}", path.display());
            }
            Ok(clip)
        }
        Opened::Speech {
            path,
            audio,
            timings,
        } => {
            let driver = Source::choose(model, timings.as_deref(), &path)?;
            let progress = Progress::default();
            let settings = SpeechSettings {
                model_style: model.map_or(0, |m| m.default_style()),
                ..SpeechSettings::default()
            };
            let clip = animate_speech(&path, Arc::new(audio), &driver, &settings, &progress)?;
            eprintln!("{}: {}", path.display(), clip.provenance.describe());
            Ok(clip)
        }
    }
}

/// The shipped sample sentence, animated by the phone-driven animator (the benchmark's motion).
fn sample_clip() -> Result<Clip> {
    let wav = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/samples/hello.wav");
    if wav.is_file() {
        return load_clip(&wav, None);
    }
    // An installed binary has no samples: a jaw opening and closing once a second.
    let rig = default_rig()?;
    let names: Vec<String> = rig.target_names().iter().map(|n| n.to_string()).collect();
    let jaw = rig
        .target_index("jawOpen")
        .context("the head has no jawOpen")?;
    let frames = (0..60)
        .map(|k| {
            let mut f = vec![0.0; names.len()];
            f[jaw] = (std::f32::consts::PI * k as f32 / 30.0).sin().abs();
            f
        })
        .collect();
    let motion = facetalk_core::Motion::new(30.0, names, frames)?;
    Ok(Clip::new(
        "a jaw cycle",
        rig,
        motion,
        facetalk_viewer::clip::Provenance::RestPose,
    ))
}

/// `--pose`: one still of the built-in head.
fn render_pose(
    headless: &Headless,
    spec: &str,
    out: &Path,
    size: (u32, u32),
    settings: &RenderSettings,
) -> Result<()> {
    let rig = default_rig()?;
    let mut weights = vec![0.0; rig.targets.len()];
    for pair in spec.split(',').filter(|p| !p.trim().is_empty()) {
        let (name, value) = pair
            .split_once('=')
            .with_context(|| format!("--pose `{pair}`: expected NAME=WEIGHT"))?;
        let index = rig
            .target_index(name.trim())
            .with_context(|| format!("--pose: the head has no blendshape `{}`", name.trim()))?;
        weights[index] = value
            .trim()
            .parse()
            .with_context(|| format!("--pose `{pair}`: `{value}` is not a number"))?;
    }
    let mut stage = Stage::new(&headless.renderer, &headless.gpu.device, rig);
    stage.set_weights(&headless.gpu.queue, &weights)?;
    let image = headless.still(&stage, size.0, size.1, settings)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let path = out.join("pose.png");
    write_png(&path, &image)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
