//! Audio in: mono samples at a known rate ([`Audio`]); with the `decode` feature (on by default)
//! WAV, FLAC, MP3 and OGG/Vorbis files decoded by `symphonia`, down-mixed to mono and resampled to
//! the models' 16 kHz ([`crate::resample`]), streaming, so memory holds only the 16 kHz output
//! (about 230 MB for an hour).

#[cfg(feature = "decode")]
mod decode;

use std::path::PathBuf;

use thiserror::Error;

#[cfg(feature = "decode")]
pub use decode::{decode_audio_16k, load_audio_16k};

/// The sample rate every model in facetalk consumes.
pub const MODEL_SAMPLE_RATE: u32 = 16_000;

/// An audio file could not be turned into samples. Every variant names the file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AudioError {
    /// The file could not be opened.
    #[error("{}: cannot read: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The file is not audio in a supported format (WAV, FLAC, MP3, OGG/Vorbis).
    #[error("{}: not a supported audio file: {detail}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        detail: String,
    },
    /// The audio stream is damaged.
    #[error("{}: cannot decode audio: {detail}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
    /// A float sample is NaN or infinite (a damaged float WAV).
    #[error("{}: the audio has a NaN or infinite sample at {at_secs:.3} s", path.display())]
    NotFinite {
        /// The file.
        path: PathBuf,
        /// Where the first such sample is, in seconds from the start.
        at_secs: f64,
    },
    /// The file holds no samples.
    #[error("{}: the audio is empty", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
}

/// Mono audio at a known sample rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    /// Samples in [-1, 1].
    pub samples: Vec<f32>,
    /// Samples per second.
    pub sample_rate: u32,
}

impl Audio {
    /// Duration in seconds.
    pub fn duration_secs(&self) -> f64 {
        self.samples.len() as f64 / f64::from(self.sample_rate)
    }
}
