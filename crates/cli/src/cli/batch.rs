//! `facetalk batch IN_DIR -o OUT_DIR`: every speech file under a folder, animated in parallel
//! into a mirror of the folder, resumably (outputs are written atomically, so an output that
//! exists is complete and is skipped unless `--force`), with a progress bar or JSON events and
//! a summary.

use std::collections::{BTreeSet, HashMap};
use std::io::IsTerminal;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use facetalk::Driver;
use facetalk::export::write::OutputFormat;
use facetalk_core::output::remove_stale_temporaries;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use super::UsageError;
use super::animate::{self, Finish, Job};
use super::options::MotionOptions;

/// The audio files a batch takes, by extension (case ignored).
pub const AUDIO_EXTENSIONS: [&str; 4] = ["wav", "flac", "mp3", "ogg"];

/// What each speech file becomes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BatchFormat {
    /// The head (or `--face`) with the animation, and the speech beside it as WAV.
    #[value(name = "glb")]
    Glb,
    /// facetalk motion JSON.
    #[value(name = "json")]
    Json,
    /// Live Link Face CSV.
    #[value(name = "csv")]
    Csv,
    /// NumPy weights (or positions with `--vertices`).
    #[value(name = "npy")]
    Npy,
    /// OVR viseme weights as JSON.
    #[value(name = "visemes.json")]
    VisemesJson,
    /// OVR viseme weights as CSV.
    #[value(name = "visemes.csv")]
    VisemesCsv,
    /// Rhubarb mouth cues.
    #[value(name = "rhubarb.tsv")]
    RhubarbTsv,
}

impl BatchFormat {
    fn output_format(self) -> OutputFormat {
        match self {
            Self::Glb => OutputFormat::Glb,
            Self::Json => OutputFormat::Json,
            Self::Csv => OutputFormat::LiveLinkCsv,
            Self::Npy => OutputFormat::Npy,
            Self::VisemesJson => OutputFormat::VisemesJson,
            Self::VisemesCsv => OutputFormat::VisemesCsv,
            Self::RhubarbTsv => OutputFormat::RhubarbTsv,
        }
    }
}

/// The batch's own arguments.
#[derive(Args, Clone, Debug)]
pub struct BatchArgs {
    /// The folder of speech files (searched recursively for .wav, .flac, .mp3 and .ogg).
    #[arg(value_name = "IN_DIR")]
    pub input: PathBuf,
    /// The folder for the outputs, created if needed; subfolders mirror IN_DIR.
    #[arg(short, long, value_name = "OUT_DIR")]
    pub output: PathBuf,
    /// What each speech file becomes.
    #[arg(long, value_enum, default_value_t = BatchFormat::Glb)]
    pub format: BatchFormat,
    /// Files animated at once (default: one per CPU core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<NonZeroUsize>,
    /// Report progress as one JSON object per line on stderr (events start, done, skipped,
    /// failed, summary) instead of a progress bar.
    #[arg(long)]
    pub json: bool,
    /// Redo outputs that already exist.
    #[arg(long)]
    pub force: bool,
    /// Run the phone-driven animator on the phone timings beside each speech file (`a/b.tsv` for
    /// `a/b.wav`) instead of the built-in model.
    #[arg(long, conflicts_with = "model")]
    pub phones_beside: bool,
}

/// One speech file and where it goes.
struct Item {
    /// The speech file.
    input: PathBuf,
    /// Its output.
    output: PathBuf,
    /// Its phone timings (`<stem>.tsv` beside it), for the phone-driven animator.
    phones: PathBuf,
    /// A reason known before starting why it cannot be done.
    refused: Option<String>,
}

/// How one file went.
enum Outcome {
    Done,
    Skipped,
    Failed(String),
}

/// Runs the batch; the exit code is 0 if every file was done or skipped, 1 if any failed.
/// Errors are [`UsageError`]s for a command line that cannot run, others where the batch
/// cannot start (the model does not load, OUT_DIR cannot be made).
pub fn run(args: &BatchArgs, options: &MotionOptions) -> Result<ExitCode> {
    let started = Instant::now();
    let usage = |message: String| anyhow::Error::new(UsageError(message));
    if !args.input.is_dir() {
        return Err(usage(format!(
            "{}: not a directory (batch takes a folder of speech files)",
            args.input.display()
        )));
    }
    let format = args.format.output_format();
    if options.vertices && format != OutputFormat::Npy {
        return Err(usage("--vertices applies to --format npy only".into()));
    }
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("{}: cannot create the output folder", args.output.display()))?;
    let input_dir = args
        .input
        .canonicalize()
        .with_context(|| format!("{}: cannot read", args.input.display()))?;
    let output_dir = args
        .output
        .canonicalize()
        .with_context(|| format!("{}: cannot read", args.output.display()))?;
    if input_dir == output_dir {
        return Err(usage(format!(
            "{}: OUT_DIR must be another folder than IN_DIR",
            args.output.display()
        )));
    }

    let model = match &options.model {
        None if args.phones_beside => None,
        _ => Some(options.load_model()?),
    };
    let animator = options.driver(model).map_err(|e| usage(format!("{e:#}")))?;
    let finish = options.finish();

    let mut speech_files = Vec::new();
    find_speech(&args.input, Path::new(""), &output_dir, &mut speech_files)?;
    let items = plan(&speech_files, args, format, &animator);
    // A run killed mid-write leaves its temporary files; those of runs still going stay.
    let folders: BTreeSet<&Path> = items.iter().filter_map(|i| i.output.parent()).collect();
    for folder in folders.into_iter().filter(|f| f.is_dir()) {
        remove_stale_temporaries(folder).with_context(|| {
            format!("{}: cannot remove stale temporary files", folder.display())
        })?;
    }
    let jobs = args
        .jobs
        .or_else(|| std::thread::available_parallelism().ok())
        .map_or(1, NonZeroUsize::get);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("cannot start the worker threads")?;
    let report = Report::new(args.json, items.len());
    let outcomes: Vec<Outcome> = pool.install(|| {
        items
            .par_iter()
            .map(|item| {
                let outcome = process(item, format, &animator, &finish, args.force, &report);
                report.progress.inc(1);
                outcome
            })
            .collect()
    });
    report.progress.finish_and_clear();
    Ok(report.summary(&items, &outcomes, started.elapsed().as_secs_f64()))
}

/// Adds the speech files under `dir` (as paths relative to the batch's IN_DIR, starting with
/// `relative`) in name order, skipping hidden entries, the output folder and links to folders.
fn find_speech(
    dir: &Path,
    relative: &Path,
    output_dir: &Path,
    found: &mut Vec<PathBuf>,
) -> Result<()> {
    let mut entries = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .collect::<std::io::Result<Vec<_>>>()
        .with_context(|| format!("{}: cannot list", dir.display()))?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let name = entry.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue;
        }
        let path = entry.path();
        let kind = entry
            .file_type()
            .with_context(|| format!("{}: cannot read", path.display()))?;
        if kind.is_dir() {
            if path.canonicalize().is_ok_and(|p| p == output_dir) {
                continue;
            }
            find_speech(&path, &relative.join(&name), output_dir, found)?;
        } else if !kind.is_symlink() || path.is_file() {
            let is_audio = path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| AUDIO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
            if is_audio {
                found.push(relative.join(&name));
            }
        }
    }
    Ok(())
}

/// Where each speech file goes; a file whose output another (earlier) file already takes, or
/// which the animator cannot do, is refused with the reason.
fn plan(
    speech_files: &[PathBuf],
    args: &BatchArgs,
    format: OutputFormat,
    animator: &Driver,
) -> Vec<Item> {
    let ending = format.ending().unwrap_or_default();
    let mut taken: HashMap<PathBuf, PathBuf> = HashMap::new();
    speech_files
        .iter()
        .map(|relative| {
            let input = args.input.join(relative);
            let stem = relative
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let output = args
                .output
                .join(relative.parent().unwrap_or(Path::new("")))
                .join(format!("{stem}{ending}"));
            let phones = input.with_extension("tsv");
            let mut refused = None;
            if let Some(first) = taken.get(&output) {
                refused = Some(format!(
                    "its output {} is already that of {}",
                    output.display(),
                    first.display()
                ));
            } else {
                taken.insert(output.clone(), input.clone());
            }
            if refused.is_none() && matches!(animator, Driver::Phones(_)) && !phones.is_file() {
                refused = Some(format!(
                    "no phone timings beside it ({}): without --model, batch animates from a \
                     .tsv of phone timings beside each speech file until the default speech \
                     model ships",
                    phones.display()
                ));
            }
            Item {
                input,
                output,
                phones,
                refused,
            }
        })
        .collect()
}

/// Animates one file unless its output exists (and not `force`).
fn process(
    item: &Item,
    format: OutputFormat,
    animator: &Driver,
    finish: &Finish,
    force: bool,
    report: &Report,
) -> Outcome {
    if let Some(reason) = &item.refused {
        report.failed(item, reason);
        return Outcome::Failed(reason.clone());
    }
    if item.output.exists() && !force {
        report.event(json!({
            "event": "skipped",
            "input": item.input.display().to_string(),
            "output": item.output.display().to_string(),
        }));
        return Outcome::Skipped;
    }
    report.event(json!({
        "event": "start",
        "input": item.input.display().to_string(),
        "output": item.output.display().to_string(),
    }));
    report
        .progress
        .set_message(item.input.display().to_string());
    let started = Instant::now();
    let job = Job {
        speech: Some(&item.input),
        phones: Some(&item.phones),
        output: &item.output,
        format,
    };
    let result = item
        .output
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .with_context(|| format!("{}: cannot create the folder", item.output.display()))
        .and_then(|()| animate::animate(&job, animator, finish));
    match result {
        Ok(written) => {
            report.event(json!({
                "event": "done",
                "input": item.input.display().to_string(),
                "output": item.output.display().to_string(),
                "frames": written.frames,
                "fps": written.fps,
                "notes": written.notes,
                "seconds": started.elapsed().as_secs_f64(),
            }));
            Outcome::Done
        }
        Err(e) => {
            let reason = format!("{e:#}");
            report.failed(item, &reason);
            Outcome::Failed(reason)
        }
    }
}

/// Progress for the user: a progress bar (on a terminal, without `--json`), or JSON events.
struct Report {
    json: bool,
    progress: ProgressBar,
}

impl Report {
    fn new(json: bool, files: usize) -> Self {
        let progress = if json || !std::io::stderr().is_terminal() {
            ProgressBar::hidden()
        } else {
            let bar =
                ProgressBar::with_draw_target(Some(files as u64), ProgressDrawTarget::stderr());
            if let Ok(style) =
                ProgressStyle::with_template("{bar:30} {pos}/{len} files, eta {eta} {wide_msg}")
            {
                bar.set_style(style);
            }
            bar
        };
        Self { json, progress }
    }

    /// Writes one JSON event line (with `--json`).
    fn event(&self, event: serde_json::Value) {
        if self.json {
            // One line per `eprintln!`, which holds the stderr lock: lines from the workers
            // never interleave.
            self.progress.suspend(|| eprintln!("{event}"));
        }
    }

    fn failed(&self, item: &Item, reason: &str) {
        self.event(json!({
            "event": "failed",
            "input": item.input.display().to_string(),
            "output": item.output.display().to_string(),
            "error": reason,
        }));
    }

    /// The summary (a JSON event, or lines naming each failure), and the exit code.
    fn summary(&self, items: &[Item], outcomes: &[Outcome], seconds: f64) -> ExitCode {
        let count = |f: fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
        let done = count(|o| matches!(o, Outcome::Done));
        let skipped = count(|o| matches!(o, Outcome::Skipped));
        let failed = count(|o| matches!(o, Outcome::Failed(_)));
        if self.json {
            self.event(json!({
                "event": "summary",
                "files": items.len(),
                "done": done,
                "skipped": skipped,
                "failed": failed,
                "seconds": seconds,
            }));
        } else {
            eprintln!(
                "batch: {} files: {done} done, {skipped} skipped (output exists; --force redoes \
                 them), {failed} failed, in {seconds:.1} s",
                items.len()
            );
            for (item, outcome) in items.iter().zip(outcomes) {
                if let Outcome::Failed(reason) = outcome {
                    eprintln!("failed: {}: {reason}", item.input.display());
                }
            }
        }
        if failed == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }
    }
}
