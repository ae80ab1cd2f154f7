//! # facetalk
//!
//! Speech in, a talking 3D face out, in pure Rust: the two-stage model of facetalk's paper (a
//! VQ-VAE motion prior and a speech-to-code transformer), ports of CodeTalker and FaceFormer, and
//! a phone-driven animator, all behind one API.
//!
//! - [`SpeechModel`]: a model — the built-in default, an export of facetalk's training, or a
//!   converted CodeTalker/FaceFormer checkpoint — run offline on an utterance
//!   ([`SpeechModel::animate`]) or live ([`SpeechSession`]: owned, `Send`, any sample rate,
//!   ARKit-named frames with their times);
//! - [`Driver`]: a model or the phone-driven animator, as the CLI, the player and engine plugins
//!   use them;
//! - [`export::write`]: a prediction written by output path (GLB, Live Link CSV, JSON, NPY,
//!   OBJ, visemes, Rhubarb cues);
//! - [`animator`]: timed ARPAbet phones (and optional prosody) into ARKit-52 motion;
//! - [`assets`]: the default head and model every install carries;
//! - [`audio`] and [`resample`]: audio files decoded (feature `decode`) and resampled to 16 kHz;
//! - [`intensity`]: motion scaled about the neutral face;
//! - [`models`]: the networks themselves, module by module as in PyTorch.
//!
//! ```
//! use facetalk::{Driver, SpeechModel, audio::Audio};
//! use std::sync::Arc;
//!
//! let driver = Driver::model(Arc::new(SpeechModel::builtin()?))?;
//! // Half a second of a 44.1 kHz signal (any rate is resampled inside).
//! let audio = Audio { samples: vec![0.0; 22_050], sample_rate: 44_100 };
//! let speech = facetalk::Speech { path: "silence.wav".as_ref(), audio: &audio };
//! let prediction = driver.animate(Some(speech), None, &mut |_, _| {})?;
//! assert_eq!(prediction.frame_count(), 15);
//! # Ok::<(), facetalk::Error>(())
//! ```

pub mod animator;
pub mod assets;
pub mod audio;
pub mod driver;
pub mod error;
pub mod export;
pub mod intensity;
pub mod models;
pub mod resample;
pub mod session;
pub mod speech_model;

pub use animator::{
    AnimatorError, ParseError, Phone, PhoneSegment, Prosody, ProsodyError, Style, animate_phones,
    parse_phone_tsv,
};
pub use driver::{Driver, PhoneSettings, PhoneTimings, Speech, load_style};
pub use error::Error;
pub use models::{CodeTalkerMode, StyleSelection};
pub use session::{LiveFrame, SpeechSession};
pub use speech_model::{Prediction, SpeechModel, VertexTopology};
