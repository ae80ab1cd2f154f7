//! Live lip-sync: samples the game feeds, animated by a [`SpeechSession`] on the async compute
//! task pool.

use std::sync::{Arc, Mutex, PoisonError};

use bevy_ecs::prelude::*;
use bevy_tasks::{AsyncComputeTaskPool, Task, TaskPool, block_on};
use facetalk::{LiveFrame, SpeechModel, SpeechSession};
use facetalk_core::arkit::{ARKIT_COUNT, index_of};

use crate::Error;

/// What the background task returns: the session back, the frames that became final (or the
/// error), and whether the audio was ended.
type Outcome = (
    Box<SpeechSession>,
    Result<Vec<LiveFrame>, facetalk::Error>,
    bool,
);

enum Worker {
    /// The session, waiting for audio.
    Idle(Box<SpeechSession>),
    /// The session, animating a batch of audio on the task pool.
    Busy(Task<Outcome>),
    /// The audio was ended and every frame collected.
    Done,
}

#[derive(Debug, Default)]
struct Pending {
    samples: Vec<f32>,
    finish: bool,
}

/// A handle to feed a [`LiveLipSync`] from anywhere (an audio callback thread, a TTS engine's
/// task): cheap to clone, `Send + Sync`. Samples wait here until the next update hands them to
/// the model.
#[derive(Clone, Debug, Default)]
pub struct LiveFeed(Arc<Mutex<Pending>>);

impl LiveFeed {
    /// Appends mono samples in [−1, 1] at the session's sample rate
    /// ([`LiveLipSync::sample_rate`]). Samples pushed after [`finish`](Self::finish) are dropped.
    pub fn push(&self, samples: &[f32]) {
        let mut pending = self.lock();
        if !pending.finish {
            pending.samples.extend_from_slice(samples);
        }
    }

    /// Ends the audio: the model flushes its look-ahead and the last frames arrive.
    pub fn finish(&self) {
        self.lock().finish = true;
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Pending> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn take(&self) -> (Vec<f32>, bool) {
        let mut pending = self.lock();
        (std::mem::take(&mut pending.samples), pending.finish)
    }
}

/// Live lip-sync on the entity's morph targets (and those of its descendants) from speech the
/// game feeds as it comes (a microphone, a TTS engine, a network voice).
///
/// Each update hands the samples fed since the last one to the [`SpeechSession`] on Bevy's
/// [`AsyncComputeTaskPool`], collects the frames of the previous batch once it is done, and shows
/// the newest final frame: the game frame never waits for the model. A frame is final once the
/// audio up to its look-ahead has arrived, so the face runs [`lookahead_ms`](Self::lookahead_ms)
/// behind the voice (about 166 ms for the built-in model fed at 16 kHz, some 30 ms more at other
/// rates), plus the model's time for the batch (a few ms per frame on one core for the built-in
/// model in a release build). To keep sound and face together, delay the sound you play by that
/// much; to show the face as early as possible, play it as it comes.
///
/// ```no_run
/// use std::sync::Arc;
/// use bevy_ecs::prelude::*;
/// use facetalk::SpeechModel;
/// use facetalk_bevy::LiveLipSync;
///
/// fn spawn_live_face(mut commands: Commands) -> Result<(), facetalk_bevy::Error> {
///     let model = Arc::new(SpeechModel::builtin()?);
///     let live = LiveLipSync::from_model(model, 48_000)?;
///     let feed = live.feed(); // give this to the microphone callback: feed.push(&samples)
///     println!("the face follows the voice {:.0} ms late", live.lookahead_ms());
///     commands.spawn(live); // on the avatar's root, beside its `SceneRoot`
///     # drop(feed);
///     Ok(())
/// }
/// ```
#[derive(Component)]
pub struct LiveLipSync {
    worker: Mutex<Worker>,
    feed: LiveFeed,
    names: Arc<[String]>,
    /// For each session channel, its ARKit index.
    arkit_of: Vec<Option<usize>>,
    lookahead_ms: f64,
    fps: f32,
    sample_rate: u32,
    latest: Option<LiveFrame>,
    frames_received: usize,
    weights: Vec<f32>,
    dirty: bool,
    last_error: Option<Arc<facetalk::Error>>,
}

impl std::fmt::Debug for LiveLipSync {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveLipSync")
            .field("sample_rate", &self.sample_rate)
            .field("fps", &self.fps)
            .field("lookahead_ms", &self.lookahead_ms)
            .field("frames_received", &self.frames_received)
            .field("last_error", &self.last_error)
            .finish_non_exhaustive()
    }
}

impl LiveLipSync {
    /// Live lip-sync through `session` (it may have been fed already: frame indices go on from
    /// its [`frames_emitted`](SpeechSession::frames_emitted)).
    pub fn new(session: SpeechSession) -> Self {
        let names = Arc::clone(session.names());
        let arkit_of = names.iter().map(|n| index_of(n)).collect();
        Self {
            lookahead_ms: session.lookahead_ms(),
            fps: session.fps(),
            sample_rate: session.sample_rate(),
            worker: Mutex::new(Worker::Idle(Box::new(session))),
            feed: LiveFeed::default(),
            names,
            arkit_of,
            latest: None,
            frames_received: 0,
            weights: vec![0.0; ARKIT_COUNT],
            dirty: false,
            last_error: None,
        }
    }

    /// A session on `model` with its default style, fed at `sample_rate` Hz.
    pub fn from_model(model: Arc<SpeechModel>, sample_rate: u32) -> Result<Self, Error> {
        let style = model.style(None)?;
        Ok(Self::new(model.session(&style, sample_rate)?))
    }

    /// A handle that feeds this session from any thread.
    pub fn feed(&self) -> LiveFeed {
        self.feed.clone()
    }

    /// Appends mono samples at [`sample_rate`](Self::sample_rate) (see [`LiveFeed::push`]).
    pub fn push_samples(&self, samples: &[f32]) {
        self.feed.push(samples);
    }

    /// Ends the audio (see [`LiveFeed::finish`]).
    pub fn finish(&self) {
        self.feed.finish();
    }

    /// The session's ARKit channel names, in the order of [`LiveFrame::weights`].
    pub fn names(&self) -> &Arc<[String]> {
        &self.names
    }

    /// How far the face runs behind the voice at least, in milliseconds: the session's
    /// [`SpeechSession::lookahead_ms`] (the model's look-ahead and, away from 16 kHz, the
    /// resampler's). The model's own time per batch comes on top.
    pub fn lookahead_ms(&self) -> f64 {
        self.lookahead_ms
    }

    /// Frames per second of the session.
    pub fn fps(&self) -> f32 {
        self.fps
    }

    /// The sample rate fed samples are at.
    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// The newest final frame received (the one shown).
    pub fn latest_frame(&self) -> Option<&LiveFrame> {
        self.latest.as_ref()
    }

    /// Frames received from the model so far.
    pub fn frames_received(&self) -> usize {
        self.frames_received
    }

    /// The shown weights, one per [`ARKIT_NAMES`](crate::ARKIT_NAMES) entry (all 0 before the
    /// first frame).
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Whether the audio was ended and its last frame received.
    pub fn is_finished(&self) -> bool {
        matches!(
            *self.worker.lock().unwrap_or_else(PoisonError::into_inner),
            Worker::Done
        )
    }

    /// Whether a batch of audio is being animated now.
    pub fn is_busy(&self) -> bool {
        matches!(
            *self.worker.lock().unwrap_or_else(PoisonError::into_inner),
            Worker::Busy(_)
        )
    }

    /// The last error of the model (the session then goes on with the next audio), if any.
    pub fn last_error(&self) -> Option<&facetalk::Error> {
        self.last_error.as_deref()
    }

    /// Whether the weights changed since the last call.
    pub(crate) fn take_dirty(&mut self) -> bool {
        std::mem::take(&mut self.dirty)
    }

    /// Collects a finished batch and starts the next one.
    fn poll(&mut self) {
        let worker = self
            .worker
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        let mut state = std::mem::replace(worker, Worker::Done);
        if let Worker::Busy(task) = state {
            state = if task.is_finished() {
                let (session, result, ended) = block_on(task);
                match result {
                    Ok(frames) => self.receive(frames),
                    Err(error) => self.last_error = Some(Arc::new(error)),
                }
                if ended {
                    Worker::Done
                } else {
                    Worker::Idle(session)
                }
            } else {
                Worker::Busy(task)
            };
        }
        if let Worker::Idle(mut session) = state {
            let (samples, finish) = self.feed.take();
            state = if samples.is_empty() && !finish {
                Worker::Idle(session)
            } else {
                let pool = AsyncComputeTaskPool::get_or_init(TaskPool::new);
                Worker::Busy(pool.spawn(async move {
                    let mut result = session.push(&samples);
                    if finish && let Ok(frames) = &mut result {
                        match session.finish() {
                            Ok(rest) => frames.extend(rest),
                            Err(error) => result = Err(error),
                        }
                    }
                    (session, result, finish)
                }))
            };
        }
        *self
            .worker
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner) = state;
    }

    fn receive(&mut self, frames: Vec<LiveFrame>) {
        self.frames_received += frames.len();
        let Some(last) = frames.into_iter().last() else {
            return;
        };
        for (channel, arkit) in self.arkit_of.iter().enumerate() {
            if let (Some(arkit), Some(&w)) = (arkit, last.weights.get(channel)) {
                self.weights[*arkit] = w;
            }
        }
        self.latest = Some(last);
        self.dirty = true;
    }
}

/// Polls every live session.
pub(crate) fn poll_live(mut lives: Query<&mut LiveLipSync>) {
    for mut live in &mut lives {
        live.poll();
    }
}
