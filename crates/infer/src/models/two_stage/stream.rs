//! The model run incrementally over one utterance: audio in, in chunks of any size, and each
//! motion frame out as soon as it is final.
//!
//! `Pipeline` chains the incremental stages — the log-mel front end frame by frame with its
//! running normalisation, the speech encoder (each motion frame gathered once its mel window has
//! arrived, each layer's output once its look-ahead has arrived, key/value caches bounded by
//! `left_context`), `audio_feature_map` and the cross-attention keys, and the autoregressive
//! decoder with the prior — so the work per frame is bounded by the attention windows, not by the
//! utterance. Every product is batch-invariant, so how the audio is chunked changes no bit of the
//! output. The offline [`TwoStageModel::animate`](super::TwoStageModel::animate) runs the same
//! pipeline over the whole input; [`MotionStream`] exposes it chunk by chunk.
//!
//! A frame is final once the audio up to its look-ahead has arrived: the newest mel frame it
//! reads (`c + R`, a 25 ms window ending `10·R + 25` ms after the frame at most) for the motion
//! frame `lookahead_frames + align_right` frames later ([`MotionStream::samples_needed`]). With a
//! Whisper front end the speech encoder reads Whisper frames (50 Hz) instead, and Whisper frame
//! `w = c + R` is final once its own look-ahead has arrived (`320·(w + n_layers·L) + 520`
//! samples, `L` = `frontend.whisper.lookahead_frames`; see [`super::whisper`]).

use std::fmt;

use facetalk_core::Tensor;
use thiserror::Error;

use super::config::ModelConfig;
use super::features::LogMelStream;
use super::speech_encoder::{LogMelEncoderState, LogMelSpeechEncoder, Wav2Vec2SpeechEncoder};
use super::stage2::{DecodeTrace, Decoded, DecoderState, SpeechToMotion};
use super::whisper::{WhisperConfig, WhisperStream};
use super::{OutputUnits, SpeechEncoder};
use crate::models::ModelError;

/// Audio samples per second of every model input.
pub const SAMPLE_RATE: u32 = 16000;

/// Why a model cannot run as a stream that equals its offline output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum NotStreamable {
    /// The front end normalises the log-mel over the whole utterance.
    #[error(
        "the front end normalises over the whole utterance (`normalization: \"utterance\"`), \
         whose statistics a stream cannot know before its end; a model exported with `causal` \
         normalisation streams exactly"
    )]
    UtteranceNormalization,
    /// The speech encoder attends to every future frame.
    #[error(
        "the speech encoder's look-ahead is unbounded (`lookahead_frames: null`), so no frame \
         is final before the end of the audio"
    )]
    UnboundedLookahead,
    /// The Whisper front end attends to every future frame.
    #[error(
        "the Whisper front end's look-ahead is unbounded (`frontend.whisper.lookahead_frames: \
         null`), so no frame is final before the end of the audio"
    )]
    UnboundedFrontEndLookahead,
    /// The wav2vec 2.0 encoder needs the whole clip.
    #[error(
        "the wav2vec 2.0 speech encoder normalises its input over the whole clip and attends to \
         all of it"
    )]
    Wav2Vec2Encoder,
}

/// The speech encoder's part of a run.
enum EncoderRun<'m> {
    /// Incremental: the front end and the encoder's state.
    LogMel {
        frontend: Box<LogMelStream<'m>>,
        encoder: &'m LogMelSpeechEncoder,
        state: LogMelEncoderState,
    },
    /// Incremental: the Whisper front end and the speech encoder's state.
    Whisper {
        frontend: Box<WhisperStream<'m>>,
        encoder: &'m LogMelSpeechEncoder,
        state: LogMelEncoderState,
    },
    /// wav2vec 2.0 sees the whole clip: the samples are kept until the end.
    Wav2Vec2 {
        encoder: &'m Wav2Vec2SpeechEncoder,
        samples: Vec<f32>,
    },
}

/// Every intermediate of a traced run, accumulated as the rows are computed.
#[derive(Debug, Default)]
pub(super) struct Recording {
    /// Un-normalised log-mel rows (Whisper: the normalised log-mel its encoder reads).
    pub logmel: Vec<f64>,
    /// Normalised log-mel rows (Whisper: its hidden states).
    pub features: Vec<f32>,
    /// wav2vec 2.0 input after normalisation.
    pub normalized_audio: Option<Vec<f32>>,
    /// wav2vec 2.0 CNN features.
    pub cnn_features: Option<Tensor>,
    /// Speech encoder output rows.
    pub encoder_output: Vec<f32>,
    /// `audio_feature_map` rows.
    pub audio_features: Vec<f32>,
    /// The decoder's per-step values.
    pub decode: DecodeTrace,
}

/// The whole model over one utterance, run incrementally (see the module documentation).
pub(super) struct Pipeline<'m> {
    fps: u32,
    stage2: &'m SpeechToMotion,
    encoder: EncoderRun<'m>,
    decoder: DecoderState,
    samples: usize,
}

impl fmt::Debug for Pipeline<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Pipeline")
            .field("samples", &self.samples)
            .field("frames", &self.decoder.frames())
            .finish_non_exhaustive()
    }
}

/// Motion frames for `samples` 16 kHz samples: `N·fps // 16000`.
pub(super) fn motion_frames(samples: usize, fps: u32) -> usize {
    (samples as u64 * u64::from(fps) / u64::from(SAMPLE_RATE)) as usize
}

impl<'m> Pipeline<'m> {
    /// A run over the whole of `samples` (pushed afterwards, in any chunks): `utterance`
    /// statistics are taken from them first.
    pub(super) fn offline(
        config: &ModelConfig,
        encoder: &'m SpeechEncoder,
        stage2: &'m SpeechToMotion,
        samples: &[f32],
        style: usize,
    ) -> Self {
        let encoder = match encoder {
            SpeechEncoder::LogMel { frontend, encoder } => EncoderRun::LogMel {
                frontend: Box::new(frontend.stream_over(samples)),
                encoder,
                state: encoder.start(),
            },
            SpeechEncoder::Whisper {
                frontend,
                normalization,
                encoder,
            } => EncoderRun::Whisper {
                frontend: Box::new(WhisperStream::over(frontend, samples, *normalization)),
                encoder,
                state: encoder.start(),
            },
            SpeechEncoder::Wav2Vec2(encoder) => EncoderRun::Wav2Vec2 {
                encoder,
                samples: Vec::with_capacity(samples.len()),
            },
        };
        Self::with_encoder(config, encoder, stage2, style)
    }

    fn with_encoder(
        config: &ModelConfig,
        encoder: EncoderRun<'m>,
        stage2: &'m SpeechToMotion,
        style: usize,
    ) -> Self {
        Self {
            fps: config.fps,
            stage2,
            encoder,
            decoder: stage2.start(style),
            samples: 0,
        }
    }

    /// Samples pushed so far.
    pub(super) fn samples(&self) -> usize {
        self.samples
    }

    /// Appends `samples` and returns the frames that became final (model units).
    pub(super) fn push(
        &mut self,
        samples: &[f32],
        rec: Option<&mut Recording>,
    ) -> Result<Decoded, ModelError> {
        self.advance(samples, false, rec)
    }

    /// Ends the utterance and returns the remaining frames (model units).
    pub(super) fn finish(&mut self, rec: Option<&mut Recording>) -> Result<Decoded, ModelError> {
        self.advance(&[], true, rec)
    }

    fn advance(
        &mut self,
        samples: &[f32],
        complete: bool,
        mut rec: Option<&mut Recording>,
    ) -> Result<Decoded, ModelError> {
        self.samples += samples.len();
        let frames = motion_frames(self.samples, self.fps);
        let encoded = match &mut self.encoder {
            EncoderRun::LogMel {
                frontend,
                encoder,
                state,
            } => {
                let mel = frontend.push(samples, rec.as_deref_mut().map(|r| &mut r.logmel));
                if let Some(r) = rec.as_deref_mut() {
                    r.features.extend_from_slice(&mel);
                }
                encoder.push(state, &mel, frames, complete)?
            }
            EncoderRun::Whisper {
                frontend,
                encoder,
                state,
            } => {
                let mut logmel = rec.as_ref().map(|_| Vec::new());
                let hidden = frontend.push(samples, complete, logmel.as_mut())?;
                if let Some(r) = rec.as_deref_mut() {
                    r.logmel
                        .extend(logmel.iter().flatten().map(|&v| f64::from(v)));
                    r.features.extend_from_slice(&hidden);
                }
                encoder.push(state, &hidden, frames, complete)?
            }
            EncoderRun::Wav2Vec2 {
                encoder,
                samples: kept,
            } => {
                kept.extend_from_slice(samples);
                if complete {
                    let out = encoder.forward(kept, frames)?;
                    if let Some(r) = rec.as_deref_mut() {
                        r.normalized_audio = Some(out.normalized_audio);
                        r.cnn_features = Some(out.cnn_features);
                    }
                    out.hidden.into_vec()
                } else {
                    Vec::new()
                }
            }
        };
        let audio = self.stage2.audio_features(&encoded)?;
        if let Some(r) = rec.as_deref_mut() {
            r.encoder_output.extend_from_slice(&encoded);
            r.audio_features.extend_from_slice(&audio);
        }
        self.stage2.push_audio(&mut self.decoder, &audio)?;
        self.stage2
            .decode_ready(&mut self.decoder, complete, rec.map(|r| &mut r.decode))
    }

    /// Positions held in every key/value cache (speech encoder layers, then the decoder's).
    #[cfg(test)]
    pub(super) fn held(&self) -> Vec<usize> {
        let mut held = match &self.encoder {
            EncoderRun::LogMel { state, .. } => state.held(),
            EncoderRun::Whisper {
                frontend, state, ..
            } => {
                let mut held = frontend.held();
                held.extend(state.held());
                held
            }
            EncoderRun::Wav2Vec2 { .. } => Vec::new(),
        };
        held.extend(self.decoder.held());
        held
    }
}

/// A loaded model animating audio as it arrives ([`TwoStageModel::stream`](super::TwoStageModel::stream)):
/// push 16 kHz mono chunks of any size, get back each motion frame (in data units, the values
/// [`animate`](super::TwoStageModel::animate) gives for the same frame, to the bit) as soon as
/// the audio up to its look-ahead has arrived; [`finish`](Self::finish) flushes the rest.
#[derive(Debug)]
pub struct MotionStream<'m> {
    pipeline: Pipeline<'m>,
    encoder: &'m LogMelSpeechEncoder,
    lookahead_frames: usize,
    timing: FeatureTiming,
    fps: u32,
    units: OutputUnits,
    emitted: usize,
}

/// When the speech encoder's input frames are final in a stream.
#[derive(Clone, Debug)]
enum FeatureTiming {
    /// Log-mel frame `k` once its window `160k .. 160k + 400` has arrived.
    LogMel {
        hop_length: usize,
        win_length: usize,
    },
    /// Whisper frame `w` once [`WhisperConfig::samples_needed`] samples have arrived.
    Whisper(WhisperConfig),
}

impl FeatureTiming {
    /// The samples that must have arrived for the first `frames` feature frames to be final.
    fn samples_for(&self, frames: usize) -> usize {
        if frames == 0 {
            return 0;
        }
        match self {
            Self::LogMel {
                hop_length,
                win_length,
            } => (frames - 1) * hop_length + win_length,
            // A stream exists only with a bounded look-ahead.
            Self::Whisper(cfg) => cfg.samples_needed(frames - 1).unwrap_or(usize::MAX),
        }
    }

    /// The audio the newest feature frame a motion frame reads (`c + R`) waits for past the
    /// motion frame's time, at most, in ms: `10·R + 25` (log-mel), or `20·R` and the Whisper
    /// frame's own look-ahead.
    fn lookahead_ms(&self, right_frames: i64) -> f64 {
        let rate = f64::from(SAMPLE_RATE);
        let right = right_frames as f64;
        match self {
            Self::LogMel {
                hop_length,
                win_length,
            } => 1000.0 * (right * *hop_length as f64 + *win_length as f64) / rate,
            Self::Whisper(cfg) => {
                cfg.lookahead_ms().unwrap_or(f64::INFINITY)
                    + 1000.0 * right / f64::from(super::whisper::FEATURE_RATE)
            }
        }
    }
}

impl<'m> MotionStream<'m> {
    /// A stream with style `style` (checked by the caller), for models that stream exactly.
    pub(super) fn start(
        config: &ModelConfig,
        encoder: &'m SpeechEncoder,
        stage2: &'m SpeechToMotion,
        style: usize,
        units: OutputUnits,
    ) -> Result<Self, NotStreamable> {
        let (run, encoder, timing) = match encoder {
            SpeechEncoder::LogMel { frontend, encoder } => {
                encoder
                    .config()
                    .lookahead_frames
                    .ok_or(NotStreamable::UnboundedLookahead)?;
                let run = EncoderRun::LogMel {
                    frontend: Box::new(frontend.stream()?),
                    encoder,
                    state: encoder.start(),
                };
                let timing = FeatureTiming::LogMel {
                    hop_length: frontend.config().hop_length,
                    win_length: frontend.config().win_length,
                };
                (run, encoder, timing)
            }
            SpeechEncoder::Whisper {
                frontend,
                normalization,
                encoder,
            } => {
                let whisper = WhisperStream::new(frontend, *normalization)?;
                encoder
                    .config()
                    .lookahead_frames
                    .ok_or(NotStreamable::UnboundedLookahead)?;
                let run = EncoderRun::Whisper {
                    frontend: Box::new(whisper),
                    encoder,
                    state: encoder.start(),
                };
                (
                    run,
                    encoder,
                    FeatureTiming::Whisper(frontend.config().clone()),
                )
            }
            SpeechEncoder::Wav2Vec2(_) => return Err(NotStreamable::Wav2Vec2Encoder),
        };
        let lookahead = encoder
            .config()
            .lookahead_frames
            .ok_or(NotStreamable::UnboundedLookahead)?;
        Ok(Self {
            pipeline: Pipeline::with_encoder(config, run, stage2, style),
            encoder,
            lookahead_frames: lookahead + config.architecture.align_right,
            timing,
            fps: config.fps,
            units,
            emitted: 0,
        })
    }

    /// Appends `samples_16k` and returns the motion frames that became final, in order (data
    /// units: `motion_dim` values per frame).
    pub fn push(&mut self, samples_16k: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
        let decoded = self.pipeline.push(samples_16k, None)?;
        Ok(self.emit(decoded))
    }

    /// Ends the audio and returns the frames not yet returned: `N·fps // 16000` frames in all
    /// for `N` samples (none if the audio was shorter than one frame).
    pub fn finish(mut self) -> Result<Vec<Vec<f32>>, ModelError> {
        self.end()
    }

    /// [`finish`](Self::finish) in place, for owners that keep the stream (the live session):
    /// nothing may be pushed afterwards.
    pub(crate) fn end(&mut self) -> Result<Vec<Vec<f32>>, ModelError> {
        let decoded = self.pipeline.finish(None)?;
        Ok(self.emit(decoded))
    }

    fn emit(&mut self, decoded: Decoded) -> Vec<Vec<f32>> {
        self.emitted += decoded.motion.len();
        self.units.apply_all(decoded)
    }

    /// Frames returned so far (the index of the next frame).
    pub fn frames_emitted(&self) -> usize {
        self.emitted
    }

    /// Samples pushed so far.
    pub fn samples_received(&self) -> usize {
        self.pipeline.samples()
    }

    /// The samples that must have arrived before frame `frame` is returned: those of the motion
    /// frame `g = frame + lookahead_frames + align_right`, and those that make the newest
    /// feature frame `g` reads (`c_g + R`) final — its mel window (log-mel front end), or
    /// `320·(c_g + R + n_layers·L) + 520` with a Whisper front end of look-ahead `L`.
    pub fn samples_needed(&self, frame: usize) -> usize {
        let g = frame + self.lookahead_frames;
        let rate = u64::from(SAMPLE_RATE);
        let for_frame = ((g as u64 + 1) * rate).div_ceil(u64::from(self.fps)) as usize;
        let for_features = self.timing.samples_for(self.encoder.mel_frames_needed(g));
        for_frame.max(for_features)
    }

    /// The audio a frame waits for past its own time, at most, in milliseconds
    /// (`lookahead.total_ms` of `model.json`): the newest feature frame (the mel window,
    /// `10·R + 25` ms; Whisper: `20·R` ms and the Whisper frame's own look-ahead,
    /// `32.5 + 20·n_layers·L` ms) and `lookahead_frames + align_right` motion frames.
    pub fn lookahead_ms(&self) -> f64 {
        self.timing.lookahead_ms(self.encoder.config().right_frames)
            + 1000.0 * self.lookahead_frames as f64 / f64::from(self.fps)
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::TwoStageModel;

    fn fixture(name: &str) -> TwoStageModel {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/fixtures/model")
            .join(name);
        TwoStageModel::load(dir).unwrap()
    }

    /// `seconds` of audio pushed a second at a time through fixture `name`: each second gives at
    /// least 26 frames; then `check(second, held)` sees the caches' sizes.
    fn push_seconds(name: &str, seconds: usize, check: impl Fn(usize, &[usize])) {
        let model = fixture(name);
        let mut pipeline =
            super::Pipeline::offline(&model.config, &model.encoder, &model.stage2, &[], 0);
        let second: Vec<f32> = (0..16000).map(|i| (i as f32 * 0.05).sin() * 0.3).collect();
        for s in 0..seconds {
            let frames = pipeline.push(&second, None).unwrap().motion.len();
            assert!(frames >= 26, "second {s}: {frames} frames");
            check(s, &pipeline.held());
        }
    }

    /// A minute of audio, pushed a second at a time: every cache stays within twice its window
    /// (plus the look-ahead), whatever the length.
    #[test]
    fn caches_are_bounded_by_the_windows() {
        // Windows: encoder left context 10 (+ look-ahead 2), decoder self-attention 20,
        // alignment 1 + 1.
        let bound = 2 * (20 + 3);
        push_seconds("tiny_causal_no_codebook", 60, |s, held| {
            assert!(held.iter().all(|&h| h <= bound), "second {s}: {held:?}");
        });
    }

    /// The same with a Whisper front end (band of 6 past and 1 future frames, 2 blocks):
    /// the Whisper blocks' caches stay within twice their band too.
    #[test]
    fn whisper_caches_are_bounded_by_the_windows() {
        // Windows: Whisper band 6 + 1, speech encoder left context 10 (+ look-ahead 1),
        // decoder self-attention 20, prior decoder 8.
        let bound = 2 * (20 + 2);
        push_seconds("tiny_whisper_two_stage", 30, |s, held| {
            assert!(
                held[..2].iter().all(|&h| h <= 2 * 8),
                "second {s}: {held:?}"
            );
            assert!(held.iter().all(|&h| h <= bound), "second {s}: {held:?}");
        });
    }

    /// An unbounded window (`self_attn_window: null`, as in `tiny_two_stage`) keeps every frame.
    #[test]
    fn an_unbounded_decoder_window_grows_with_the_input() {
        let model = fixture("tiny_two_stage");
        let second = vec![0.1f32; 16000];
        let mut pipeline =
            super::Pipeline::offline(&model.config, &model.encoder, &model.stage2, &[], 0);
        for _ in 0..10 {
            pipeline.push(&second, None).unwrap();
        }
        let decoded = pipeline.decoder.frames();
        let held = pipeline.decoder.held();
        assert!(
            decoded >= 290 && held[0] == decoded,
            "{held:?} for {decoded} frames"
        );
    }
}
