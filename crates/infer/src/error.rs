//! The crate's one error type: what every top-level entry point ([`SpeechModel`](crate::SpeechModel),
//! [`SpeechSession`](crate::SpeechSession), [`Driver`](crate::Driver),
//! [`write_prediction`](crate::export::write::write_prediction)) returns. Each variant keeps the
//! error of the module that failed as its source, and every message names the file concerned.

use std::path::PathBuf;

use facetalk_core::import::ImportError;
use facetalk_core::{MeshError, WeightsError};
use thiserror::Error;

use crate::animator::{AnimatorError, ParseError, ProsodyError};
use crate::audio::AudioError;
use crate::export::ExportError;
use crate::intensity::IntensityError;
use crate::models::ModelError;
use crate::resample::ResampleError;

/// Why facetalk could not do what was asked.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// A model could not be loaded or run.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A weights file is unreadable or lacks a tensor.
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// An audio file could not be decoded.
    #[error(transparent)]
    Audio(#[from] AudioError),
    /// Samples could not be resampled to 16 kHz.
    #[error(transparent)]
    Resample(#[from] ResampleError),
    /// A motion could not be written.
    #[error(transparent)]
    Export(#[from] ExportError),
    /// A mesh or avatar could not be imported.
    #[error(transparent)]
    Import(#[from] ImportError),
    /// A mesh could not be deformed.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// An intensity outside its range.
    #[error(transparent)]
    Intensity(#[from] IntensityError),
    /// A file could not be read.
    #[error("{}: cannot read {what}: {cause}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the file holds (`phone timings`, `the style`, …).
        what: &'static str,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// A phone-timing file is malformed.
    #[error("{}: {cause}", path.display())]
    PhoneTimings {
        /// The file.
        path: PathBuf,
        /// The line and what is wrong with it.
        cause: ParseError,
    },
    /// The speech could not be analysed for loudness and pitch.
    #[error("{}: cannot analyse the speech: {cause}", path.display())]
    Prosody {
        /// The speech file.
        path: PathBuf,
        /// What went wrong.
        cause: ProsodyError,
    },
    /// The phone-driven animator rejected its input.
    #[error("{}: cannot animate: {cause}", path.display())]
    Animator {
        /// The phone-timing file.
        path: PathBuf,
        /// What went wrong.
        cause: AnimatorError,
    },
    /// A style that does not exist or does not apply (a model's style name, a style preset, a
    /// style file).
    #[error("{0}")]
    Style(String),
    /// A request this model or driver cannot serve (a vertex model for a blendshape consumer,
    /// a stream of a model that needs the whole clip, phone-driven animation without timings).
    #[error("{0}")]
    Unsupported(String),
}
