//! The `facetalk` command-line tool.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use facetalk_core::arkit::ARKIT_NAMES;
use facetalk_core::gltf_export::write_animation_glb;
use facetalk_core::output::write_atomic;
use facetalk_core::{MorphRig, Motion};
use facetalk_infer::animator::STYLE_PRESETS;
use facetalk_infer::assets::default_head;
use facetalk_infer::audio::load_audio_16k;
use facetalk_infer::{Prosody, Style, animate_phones, parse_phone_tsv};

/// Speech in, a talking 3D face out.
#[derive(Parser)]
#[command(name = "facetalk", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Animate the face from phone timings (`start<TAB>end<TAB>phone`, ARPAbet, seconds).
    ///
    /// The output format follows OUT's extension: `.json` (facetalk motion: fps, names, frames)
    /// or `.glb` (the default head with the animation).
    Animate {
        /// Phone timings, one `start end phone` line per segment (`sil`, `sp`, `pau` = silence).
        #[arg(long, value_name = "TIMINGS.tsv")]
        phones: PathBuf,
        /// Output file: `.json` or `.glb`.
        #[arg(short, long, value_name = "OUT")]
        output: PathBuf,
        /// Frames per second of the motion.
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        /// A style preset (see `facetalk info`) or a JSON file of style parameters.
        #[arg(long, default_value = "neutral")]
        style: String,
        /// Seed for blinks, gaze and other stochastic detail (same seed, same motion).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The speech the timings belong to: its loudness and pitch then shape articulation,
        /// brows and accents.
        #[arg(long, value_name = "SPEECH")]
        audio: Option<PathBuf>,
    },
    /// Describe the built-in head, its blendshapes and the style presets.
    Info,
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
    match cli.command {
        Command::Animate {
            phones,
            output,
            fps,
            style,
            seed,
            audio,
        } => animate(&phones, &output, fps, &style, seed, audio.as_deref()),
        Command::Info => info(),
    }
}

/// Output formats chosen by extension.
enum OutputFormat {
    Json,
    Glb,
}

impl OutputFormat {
    fn of(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("json") => Ok(Self::Json),
            Some("glb") => Ok(Self::Glb),
            _ => bail!(
                "{}: unknown output format (use .json or .glb)",
                path.display()
            ),
        }
    }
}

fn animate(
    phones_path: &Path,
    output: &Path,
    fps: f32,
    style: &str,
    seed: u64,
    audio: Option<&Path>,
) -> Result<()> {
    let format = OutputFormat::of(output)?;
    let text = std::fs::read_to_string(phones_path)
        .with_context(|| format!("{}: cannot read phone timings", phones_path.display()))?;
    let phones = parse_phone_tsv(&text).with_context(|| format!("{}", phones_path.display()))?;
    let style = load_style(style)?;
    let prosody = match audio {
        Some(path) => {
            let audio = load_audio_16k(path)?;
            Some(
                Prosody::from_samples(&audio.samples, audio.sample_rate, fps)
                    .with_context(|| format!("{}: cannot analyse the speech", path.display()))?,
            )
        }
        None => None,
    };
    let motion = animate_phones(&phones, prosody.as_ref(), &style, fps, seed)
        .with_context(|| format!("{}: cannot animate", phones_path.display()))?;
    match format {
        OutputFormat::Json => write_atomic(output, motion.to_json().as_bytes())
            .with_context(|| format!("{}: cannot write", output.display()))?,
        OutputFormat::Glb => write_glb(output, &motion)?,
    }
    eprintln!(
        "wrote {} ({} frames, {:.2} s at {} fps)",
        output.display(),
        motion.frames.len(),
        motion.duration_secs(),
        motion.fps
    );
    Ok(())
}

fn write_glb(output: &Path, motion: &Motion) -> Result<()> {
    let head: MorphRig = default_head().context("the built-in head is damaged")?;
    write_animation_glb(output, &head, Some(motion))?;
    Ok(())
}

/// A preset name, or a path to a JSON style file.
fn load_style(spec: &str) -> Result<Style> {
    if let Some(style) = Style::preset(spec) {
        return Ok(style);
    }
    let path = Path::new(spec);
    if !path.exists() {
        bail!(
            "unknown style `{spec}`: use a preset ({}) or a JSON style file",
            STYLE_PRESETS.join(", ")
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the style", path.display()))?;
    let style: Style = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid style", path.display()))?;
    if let Err((field, value)) = style.validate() {
        bail!(
            "{}: style field `{field}` = {value} is out of range",
            path.display()
        );
    }
    Ok(style)
}

fn info() -> Result<()> {
    let head = default_head().context("the built-in head is damaged")?;
    println!("facetalk {}", env!("CARGO_PKG_VERSION"));
    println!(
        "built-in head: {} vertices, {} triangles, materials: {}",
        head.mesh.vertex_count(),
        head.mesh.triangles().count(),
        head.mesh
            .materials
            .iter()
            .map(|m| m.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("blendshapes ({}):", ARKIT_NAMES.len());
    for names in head.target_names().chunks(6) {
        println!("  {}", names.join(" "));
    }
    println!("style presets: {}", STYLE_PRESETS.join(", "));
    Ok(())
}
