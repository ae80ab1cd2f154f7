//! Pure-Rust ports of two published speech-driven face models, run from their official checkpoints
//! (converted by `training/convert_peer.py`): FaceFormer (Fan et al. 2022, `EvelynFan/FaceFormer`)
//! and CodeTalker (Xing et al. 2023, `Doubiiu/CodeTalker`).
//!
//! One module per PyTorch module family, with PyTorch's attribute names, so that a tensor name
//! means the same on both sides:
//!
//! - [`wav2vec2`]: the shared audio encoder (HF `Wav2Vec2Model` with the peers' `forward`);
//! - [`decoder`]: the periodic positional encoding, the biased and alignment masks, and
//!   `nn.TransformerDecoder`, run with a key/value cache;
//! - [`faceformer`]: FaceFormer's `predict`;
//! - [`codetalker`]: CodeTalker's stage-1 VQ-VAE and stage-2 `predict`, exact or fast;
//! - [`peer`]: a converted model directory ([`PeerModel`]) and what it predicts ([`VertexMotion`]);
//! - [`audio`]: reading 16 kHz WAV files and the wav2vec2 input normalisation.
//!
//! [`two_stage`] runs our own model, exported by `training/facetalk_train`, with the same building
//! blocks.
//!
//! `../shared/reference/codetalker-faceformer.md` (in the project's shared material) describes the
//! official behaviour these ports reproduce, quirks included.

pub mod audio;
pub mod codetalker;
pub mod decoder;
pub mod faceformer;
mod layers;
pub mod peer;
pub mod two_stage;
pub mod wav2vec2;

use std::path::PathBuf;

use facetalk_core::{ShapeError, WeightsError};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use codetalker::CodeTalkerMode;
pub use peer::{Architecture, PeerConfig, PeerModel, PeerNet, VertexMotion};

/// Why a peer model could not be loaded or run.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A weights file is unreadable, or lacks a tensor of the expected name and shape.
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// Tensors of unexpected shapes met inside a model (a configuration that does not fit its
    /// weights).
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// A file of the model directory or an audio file could not be read.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// A model's `config.json` is not valid JSON of the expected form.
    #[error("{}: invalid model config: {cause}", path.display())]
    ConfigJson {
        /// The file.
        path: PathBuf,
        /// The parse error.
        cause: serde_json::Error,
    },
    /// The configuration is inconsistent.
    #[error("invalid model config: {0}")]
    Config(String),
    /// The configuration asks for a variant these ports do not implement.
    #[error("unsupported model configuration: {0}")]
    Unsupported(String),
    /// The audio is too short to give a single motion frame.
    #[error("{samples} audio samples are too few for one motion frame")]
    AudioTooShort {
        /// Number of samples given.
        samples: usize,
    },
    /// The model cannot run as a stream that equals its offline output.
    #[error("this model cannot be streamed: {0}")]
    NotStreamable(#[from] two_stage::NotStreamable),
    /// A style selection names a subject the model was not trained on, or a mix weight outside
    /// [0, 1].
    #[error("invalid style: {0}")]
    Style(String),
}

/// The training data a peer checkpoint was made for, which fixes its audio path and frame rate
/// (the official `dataset` argument).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Dataset {
    /// VOCASET: 30 fps; the 50 Hz CNN features are resampled to 30 Hz, one audio frame per motion
    /// frame.
    #[serde(rename = "vocaset")]
    Vocaset,
    /// BIWI: 25 fps; the features stay at 50 Hz (an odd last frame dropped), two audio frames per
    /// motion frame.
    #[serde(rename = "BIWI")]
    Biwi,
}

impl Dataset {
    /// The motion frame rate.
    pub fn fps(self) -> f32 {
        match self {
            Self::Vocaset => 30.0,
            Self::Biwi => 25.0,
        }
    }

    /// The number of encoder frames for `cnn_frames` CNN frames: `int(S/50.0·30)` in floating point
    /// as the official code computes it (so 205 gives 122, not 123) for VOCASET; `S` rounded down
    /// to even for BIWI.
    pub fn hidden_frames(self, cnn_frames: usize) -> usize {
        match self {
            Self::Vocaset => ((cnn_frames as f64 / 50.0) * 30.0) as usize,
            Self::Biwi => cnn_frames - cnn_frames % 2,
        }
    }

    /// The number of motion frames for `hidden_frames` encoder frames (the official `frame_num`).
    pub fn motion_frames(self, hidden_frames: usize) -> usize {
        match self {
            Self::Vocaset => hidden_frames,
            Self::Biwi => hidden_frames / 2,
        }
    }
}

/// Which training subject's speaking style to animate with (the one-hot of the official `predict`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StyleSelection {
    /// The style of training subject `index` (the order of `train_subjects`).
    Subject(usize),
    /// A blend of two subjects' styles: `weight·style(first) + (1 − weight)·style(second)`
    /// (CodeTalker's `one_hot`, `one_hot2`, `weight_of_one_hot`; for FaceFormer the same soft
    /// one-hot through `obj_vector`).
    Mix {
        /// The subject weighted by `weight`.
        first: usize,
        /// The subject weighted by `1 − weight`.
        second: usize,
        /// In [0, 1].
        weight: f32,
    },
}

impl StyleSelection {
    /// The `(subject, weight)` pairs of the selection, checked against `subjects` training
    /// subjects; the second weight is `1 − weight` computed in `f64`, as Python does.
    pub fn components(&self, subjects: usize) -> Result<Vec<(usize, f32)>, ModelError> {
        let check = |i: usize| {
            if i < subjects {
                Ok(i)
            } else {
                Err(ModelError::Style(format!(
                    "subject {i} does not exist: the model has {subjects} training subjects"
                )))
            }
        };
        match *self {
            Self::Subject(i) => Ok(vec![(check(i)?, 1.0)]),
            Self::Mix {
                first,
                second,
                weight,
            } => {
                if !(0.0..=1.0).contains(&weight) {
                    return Err(ModelError::Style(format!(
                        "mix weight {weight} is outside [0, 1]"
                    )));
                }
                Ok(vec![
                    (check(first)?, weight),
                    (check(second)?, (1.0 - f64::from(weight)) as f32),
                ])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_counts_follow_the_official_arithmetic() {
        assert_eq!(Dataset::Vocaset.hidden_frames(74), 44);
        assert_eq!(Dataset::Vocaset.hidden_frames(149), 89);
        for s in [205, 410, 820, 845, 1615] {
            assert_eq!(
                Dataset::Vocaset.hidden_frames(s),
                s * 3 / 5 - 1,
                "float truncation at S = {s}"
            );
        }
        assert_eq!(Dataset::Biwi.hidden_frames(149), 148);
        assert_eq!(Dataset::Biwi.motion_frames(148), 74);
        assert_eq!(
            Dataset::Biwi.motion_frames(Dataset::Biwi.hidden_frames(1)),
            0
        );
    }

    #[test]
    fn style_components_are_checked() {
        assert_eq!(
            StyleSelection::Subject(2).components(4).unwrap(),
            [(2, 1.0)]
        );
        let mix = StyleSelection::Mix {
            first: 0,
            second: 3,
            weight: 0.25,
        };
        assert_eq!(mix.components(4).unwrap(), [(0, 0.25), (3, 0.75)]);
        assert!(StyleSelection::Subject(4).components(4).is_err());
        let bad = StyleSelection::Mix {
            first: 0,
            second: 1,
            weight: 1.5,
        };
        assert!(matches!(bad.components(4), Err(ModelError::Style(_))));
    }
}
