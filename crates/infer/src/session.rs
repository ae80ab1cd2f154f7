//! A live speech session: an owned, `'static + Send` stream over a shared model, for a game's
//! microphone, a TTS engine or a network feed. Samples go in at any rate, in chunks of any size;
//! ARKit-named frames with their times come out as soon as the audio up to their look-ahead has
//! arrived, each equal to the offline [`SpeechModel::animate`] frame (the resampler aside, to the
//! bit).

use std::sync::Arc;

use self_cell::self_cell;

use crate::Error;
use crate::models::StyleSelection;
use crate::models::two_stage::MotionStream;
use crate::resample::Resampler;
use crate::speech_model::{SpeechModel, own_style_index};

self_cell!(
    /// The model and a stream borrowing it, kept together so the session owns both.
    struct OwnedStream {
        owner: Arc<SpeechModel>,
        #[not_covariant]
        dependent: MotionStream,
    }
);

/// One frame of a live session.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct LiveFrame {
    /// The frame's index from the start of the session.
    pub index: usize,
    /// Its time in the audio, in seconds: `index / fps`.
    pub time_secs: f64,
    /// One weight per [`SpeechSession::names`] entry, in [0, 1].
    pub weights: Vec<f32>,
}

/// A model animating audio as it arrives (see the module documentation).
///
/// ```
/// use std::sync::Arc;
/// use facetalk::SpeechModel;
///
/// let model = Arc::new(SpeechModel::builtin()?);
/// let mut session = model.session(&model.style(None)?, 48_000)?;
/// let mut frames = Vec::new();
/// for _ in 0..10 {
///     // 100 ms of (silent) microphone input at 48 kHz.
///     frames.extend(session.push(&[0.0; 4_800])?);
/// }
/// frames.extend(session.finish()?);
/// assert_eq!(frames.len(), 30, "one second at 30 fps");
/// let jaw = session.names().iter().position(|n| n == "jawOpen").unwrap();
/// assert!(frames.iter().all(|f| f.weights[jaw] < 0.2), "silence keeps the mouth shut");
/// # Ok::<(), facetalk::Error>(())
/// ```
pub struct SpeechSession {
    stream: OwnedStream,
    resampler: Resampler,
    names: Arc<[String]>,
    fps: f32,
    emitted: usize,
    finished: bool,
}

impl std::fmt::Debug for SpeechSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpeechSession")
            .field("sample_rate", &self.resampler.input_rate())
            .field("fps", &self.fps)
            .field("emitted", &self.emitted)
            .field("finished", &self.finished)
            .finish_non_exhaustive()
    }
}

impl SpeechSession {
    /// A session on `model` (an ARKit blendshape model of facetalk's that streams exactly, such
    /// as the built-in one) with `style`, taking samples at `sample_rate` Hz.
    pub fn new(
        model: Arc<SpeechModel>,
        style: &StyleSelection,
        sample_rate: u32,
    ) -> Result<Self, Error> {
        let names: Arc<[String]> = model
            .blendshape_names()
            .ok_or_else(|| {
                Error::Unsupported(
                    "a live session needs a blendshape model; this one predicts vertices".into(),
                )
            })?
            .into();
        let style = own_style_index(style)?;
        let fps = model.fps();
        let resampler = Resampler::new(sample_rate)?;
        let stream = OwnedStream::try_new(model, |model| {
            match &**model {
            SpeechModel::TwoStage(m) => m.stream(style).map_err(Error::from),
            SpeechModel::Peer(_) => Err(Error::Unsupported(
                "converted CodeTalker/FaceFormer models cannot stream: their wav2vec 2.0 encoder needs the whole clip".into(),
            )),
        }
        })?;
        Ok(Self {
            stream,
            resampler,
            names,
            fps,
            emitted: 0,
            finished: false,
        })
    }

    /// The ARKit blendshape names, in the order of every frame's weights.
    pub fn names(&self) -> &Arc<[String]> {
        &self.names
    }

    /// Frames per second.
    pub fn fps(&self) -> f32 {
        self.fps
    }

    /// The sample rate pushed samples are at.
    pub fn sample_rate(&self) -> u32 {
        self.resampler.input_rate()
    }

    /// Frames returned so far (the index of the next one).
    pub fn frames_emitted(&self) -> usize {
        self.emitted
    }

    /// The most audio a frame waits for past its own time before [`push`](Self::push) returns
    /// it, in milliseconds: the model's look-ahead (`lookahead.total_ms` of its `model.json`)
    /// and, away from 16 kHz, the resampler's.
    pub fn lookahead_ms(&self) -> f64 {
        self.stream.with_dependent(|_, s| s.lookahead_ms()) + self.resampler.latency_ms()
    }

    /// Appends mono samples in [−1, 1] and returns the frames that became final, in order.
    pub fn push(&mut self, samples: &[f32]) -> Result<Vec<LiveFrame>, Error> {
        if self.finished {
            return Err(Error::Unsupported(
                "the session was finished; start a new one".into(),
            ));
        }
        self.resampler.push(samples.iter().copied())?;
        let ready = self.resampler.take();
        let rows = self.stream.with_dependent_mut(|_, s| s.push(&ready))?;
        Ok(self.frames(rows))
    }

    /// Ends the audio and returns the frames not yet returned: `N·fps // 16000` frames in all for
    /// `N` samples at 16 kHz. Later pushes are refused.
    pub fn finish(&mut self) -> Result<Vec<LiveFrame>, Error> {
        if self.finished {
            return Ok(Vec::new());
        }
        self.finished = true;
        let rest = self.resampler.finish()?;
        let mut rows = self.stream.with_dependent_mut(|_, s| s.push(&rest))?;
        rows.extend(self.stream.with_dependent_mut(|_, s| s.end())?);
        Ok(self.frames(rows))
    }

    fn frames(&mut self, rows: Vec<Vec<f32>>) -> Vec<LiveFrame> {
        rows.into_iter()
            .map(|weights| {
                let index = self.emitted;
                self.emitted += 1;
                LiveFrame {
                    index,
                    time_secs: index as f64 / f64::from(self.fps),
                    weights,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::audio::Audio;
    use crate::models::CodeTalkerMode;
    use crate::speech_model::Prediction;

    fn assert_send_static<T: Send + 'static>() {}

    #[test]
    fn a_session_can_live_in_an_engine_component() {
        assert_send_static::<SpeechSession>();
    }

    #[test]
    fn at_16_khz_the_session_equals_the_offline_run_to_the_bit() {
        let model = Arc::new(SpeechModel::builtin().unwrap());
        let style = model.style(None).unwrap();
        let samples: Vec<f32> = (0..24_000)
            .map(|i| ((i as f32 * 0.031).sin() * (i as f32 * 0.0007).sin()) * 0.4)
            .collect();
        let audio = Audio {
            samples: samples.clone(),
            sample_rate: 16_000,
        };
        let Prediction::Blendshapes(offline) = model
            .animate(&audio, &style, CodeTalkerMode::Exact, &mut |_, _| {})
            .unwrap()
        else {
            panic!("the built-in model predicts blendshapes");
        };
        let mut session = model.session(&style, 16_000).unwrap();
        let mut live = Vec::new();
        for chunk in samples.chunks(533) {
            live.extend(session.push(chunk).unwrap());
        }
        live.extend(session.finish().unwrap());
        assert_eq!(session.names().as_ref(), offline.names.as_slice());
        assert_eq!(live.len(), offline.frames.len());
        for (frame, expected) in live.iter().zip(&offline.frames) {
            assert_eq!(&frame.weights, expected, "frame {}", frame.index);
            assert_eq!(frame.time_secs, frame.index as f64 / 30.0);
        }
        assert!(
            session.push(&[0.0]).is_err(),
            "finished sessions refuse audio"
        );
        assert!((session.lookahead_ms() - 165.8).abs() < 1.0);
    }

    #[test]
    fn other_rates_add_the_resampler_to_the_look_ahead() {
        let model = Arc::new(SpeechModel::builtin().unwrap());
        let style = model.style(None).unwrap();
        let at_16k = model.session(&style, 16_000).unwrap().lookahead_ms();
        let at_44k = model.session(&style, 44_100).unwrap().lookahead_ms();
        assert!(
            at_44k > at_16k + 20.0 && at_44k < at_16k + 40.0,
            "{at_44k} vs {at_16k}"
        );
        assert!(model.session(&style, 0).is_err());
    }
}
