//! The `facetalk` command-line tool.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use facetalk::SpeechModel;
use facetalk::animator::STYLE_PRESETS;
use facetalk::assets::default_head;
use facetalk::export::write::OutputFormat;
use facetalk_core::arkit::ARKIT_NAMES;

use cli::UsageError;
use cli::animate::{Job, animate};
use cli::batch::{self, BatchArgs};
use cli::options::MotionOptions;

/// Speech in, a talking 3D face out.
#[derive(Parser)]
#[command(name = "facetalk", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Animate a face from phone timings (`--phones`) or with a model (`--model`).
    ///
    /// The output format follows OUT: `.glb` (the head, or `--face`, with the animation; the
    /// speech is copied beside it as `.wav`), `.json` (facetalk motion: fps, names, frames,
    /// audio), `.csv` (Live Link Face), `.npy` (T×52 weights, or T×V×3 positions with
    /// `--vertices` or a vertex model), `.visemes.json` / `.visemes.csv` (the 15 OVR visemes per
    /// frame), `.rhubarb.tsv` (Rhubarb mouth cues), or a directory ending in `/` (one OBJ per
    /// frame).
    Animate {
        /// The speech (WAV, FLAC, MP3, OGG; any rate). With `--phones` it is optional, and its
        /// loudness and pitch shape articulation, brows and accents.
        #[arg(value_name = "SPEECH")]
        speech: Option<PathBuf>,
        /// Phone timings, one `start<TAB>end<TAB>phone` line per segment (ARPAbet, seconds;
        /// `sil`, `sp`, `pau` = silence).
        #[arg(long, value_name = "TIMINGS.tsv", conflicts_with = "model")]
        phones: Option<PathBuf>,
        /// Output: a `.glb`, `.json`, `.csv`, `.npy`, `.visemes.json`, `.visemes.csv` or
        /// `.rhubarb.tsv` file, or a directory ending in `/`.
        #[arg(short, long, value_name = "OUT")]
        output: PathBuf,
        #[command(flatten)]
        options: MotionOptions,
    },
    /// Animate every speech file under a folder into another, in parallel and resumably.
    ///
    /// The built-in model animates each file, or `--model DIR`, or with `--phones-beside` the
    /// phone-driven animator on the timings beside each file (`NAME.tsv` for `NAME.wav`). Exit code 0 when every file was done or skipped, 1 when any failed, 2 for a
    /// command line that cannot run.
    Batch {
        #[command(flatten)]
        args: BatchArgs,
        #[command(flatten)]
        options: MotionOptions,
    },
    /// Describe the built-in head and the style presets, or a model (`--model`).
    Info {
        /// A model directory to describe.
        #[arg(long, value_name = "DIR")]
        model: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Animate {
            speech,
            phones,
            output,
            options,
        } => {
            animate_one(speech, phones, output, &options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Batch { args, options } => batch::run(&args, &options),
        Command::Info { model: Some(dir) } => {
            let model = SpeechModel::from_path(&dir)?;
            println!("model: {}", dir.display());
            println!("{}", model.describe());
            Ok(ExitCode::SUCCESS)
        }
        Command::Info { model: None } => {
            info()?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `facetalk animate`.
fn animate_one(
    speech: Option<PathBuf>,
    phones: Option<PathBuf>,
    output: PathBuf,
    options: &MotionOptions,
) -> Result<()> {
    let format = OutputFormat::of(&output)?;
    if options.vertices && format != OutputFormat::Npy {
        bail!("--vertices applies to .npy output only");
    }
    let model = match (&phones, &options.model) {
        (Some(_), _) => None,
        (None, Some(_)) if speech.is_none() => bail!("--model needs the SPEECH to animate"),
        (None, None) if speech.is_none() => {
            bail!("give the SPEECH to animate (or --phones TIMINGS.tsv)")
        }
        (None, _) => Some(options.load_model()?),
    };
    let driver = options.driver(model)?;
    let job = Job {
        speech: speech.as_deref(),
        phones: phones.as_deref(),
        output: &output,
        format,
    };
    let written = animate(&job, &driver, &options.finish())?;
    for note in &written.notes {
        eprintln!("{note}");
    }
    eprintln!(
        "wrote {} ({} frames, {:.2} s at {} fps)",
        output.display(),
        written.frames,
        written.frames as f32 / written.fps,
        written.fps
    );
    Ok(())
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
