//! The `facetalk` command-line tool.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use facetalk_core::arkit::ARKIT_NAMES;
use facetalk_core::gltf_export::write_animation_glb;
use facetalk_core::import::load_gltf_rig;
use facetalk_core::output::write_atomic;
use facetalk_core::{MorphRig, Motion};
use facetalk_infer::animator::STYLE_PRESETS;
use facetalk_infer::assets::default_head;
use facetalk_infer::audio::load_audio_16k;
use facetalk_infer::export::avatar::animate_avatar;
use facetalk_infer::export::obj_sequence::write_obj_sequence;
use facetalk_infer::export::{live_link, npy};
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
    /// The output format follows OUT: `.glb` (the head, or `--face`, with the animation), `.json`
    /// (facetalk motion: fps, names, frames, audio), `.csv` (Live Link Face), `.npy` (T×52
    /// weights, or T×V×3 positions with `--vertices`), or a directory (one OBJ per frame).
    Animate {
        /// Phone timings, one `start end phone` line per segment (`sil`, `sp`, `pau` = silence).
        #[arg(long, value_name = "TIMINGS.tsv")]
        phones: PathBuf,
        /// Output: a `.glb`, `.json`, `.csv` or `.npy` file, or a directory (ending in `/`).
        #[arg(short, long, value_name = "OUT")]
        output: PathBuf,
        /// Drive this glTF avatar (`.glb`) instead of the built-in head; its morph targets are
        /// matched to ARKit names.
        #[arg(long, value_name = "AVATAR.glb")]
        face: Option<PathBuf>,
        /// With `.npy` output: vertex positions (T×V×3) instead of blendshape weights.
        #[arg(long)]
        vertices: bool,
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
            face,
            vertices,
            fps,
            style,
            seed,
            audio,
        } => {
            let target = Target {
                output,
                face,
                vertices,
            };
            animate(&phones, &target, fps, &style, seed, audio.as_deref())
        }
        Command::Info => info(),
    }
}

/// Where and how the motion goes.
struct Target {
    output: PathBuf,
    face: Option<PathBuf>,
    vertices: bool,
}

/// Output formats, chosen by the output path.
enum OutputFormat {
    Glb,
    Json,
    LiveLinkCsv,
    Npy,
    ObjDirectory,
}

impl OutputFormat {
    fn of(path: &Path) -> Result<Self> {
        let is_dir = path.is_dir() || path.as_os_str().to_string_lossy().ends_with('/');
        if is_dir {
            return Ok(Self::ObjDirectory);
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("glb") => Ok(Self::Glb),
            Some("json") => Ok(Self::Json),
            Some("csv") => Ok(Self::LiveLinkCsv),
            Some("npy") => Ok(Self::Npy),
            _ => bail!(
                "{}: unknown output format (use .glb, .json, .csv, .npy, or a directory ending in /)",
                path.display()
            ),
        }
    }
}

fn animate(
    phones_path: &Path,
    target: &Target,
    fps: f32,
    style: &str,
    seed: u64,
    audio: Option<&Path>,
) -> Result<()> {
    let format = OutputFormat::of(&target.output)?;
    if target.vertices && !matches!(format, OutputFormat::Npy) {
        bail!("--vertices applies to .npy output only");
    }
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
    write_motion(&motion, format, target, audio)?;
    eprintln!(
        "wrote {} ({} frames, {:.2} s at {} fps)",
        target.output.display(),
        motion.frames.len(),
        motion.duration_secs(),
        motion.fps
    );
    Ok(())
}

fn write_motion(
    motion: &Motion,
    format: OutputFormat,
    target: &Target,
    audio: Option<&Path>,
) -> Result<()> {
    let out = target.output.as_path();
    let write = |bytes: &[u8]| {
        write_atomic(out, bytes).with_context(|| format!("{}: cannot write", out.display()))
    };
    match format {
        OutputFormat::Json => {
            let mut value = serde_json::to_value(motion)?;
            value["audio"] = serde_json::json!(audio.map(|a| a.display().to_string()));
            write(serde_json::to_string(&value)?.as_bytes())
        }
        OutputFormat::LiveLinkCsv => write(live_link::to_csv(motion).as_bytes()),
        OutputFormat::Npy if !target.vertices => write(&npy::weights_npy(motion)?),
        OutputFormat::Npy => {
            let rig = load_rig(target.face.as_deref())?;
            write(&npy::vertices_npy(&rig, motion)?)
        }
        OutputFormat::ObjDirectory => {
            let rig = load_rig(target.face.as_deref())?;
            Ok(write_obj_sequence(out, &rig, motion)?)
        }
        OutputFormat::Glb => match &target.face {
            None => {
                let head = load_rig(None)?;
                Ok(write_animation_glb(out, &head, Some(motion))?)
            }
            Some(avatar) => {
                let bytes = std::fs::read(avatar)
                    .with_context(|| format!("{}: cannot read the avatar", avatar.display()))?;
                let (glb, reports) = animate_avatar(&bytes, avatar, motion)?;
                for report in &reports {
                    let r = &report.retarget;
                    let matched = r.source.iter().filter(|s| s.is_some()).count();
                    eprintln!(
                        "{}: {matched} of {} morph targets driven",
                        report.mesh,
                        r.source.len()
                    );
                    if !r.unmatched_targets.is_empty() {
                        eprintln!(
                            "  not ARKit (left at 0): {}",
                            r.unmatched_targets.join(", ")
                        );
                    }
                    if !r.missing_arkit.is_empty() {
                        eprintln!("  ARKit shapes it lacks: {}", r.missing_arkit.join(", "));
                    }
                }
                write(&glb)
            }
        },
    }
}

/// The built-in head, or the avatar's morph rig.
fn load_rig(face: Option<&Path>) -> Result<MorphRig> {
    match face {
        None => default_head().context("the built-in head is damaged"),
        Some(path) => Ok(load_gltf_rig(path)?),
    }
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
