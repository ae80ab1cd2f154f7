//! A prepared clip played on a clock: its own, or the position of its audio.

use std::time::Duration;

#[cfg(feature = "audio")]
use bevy_audio::{AudioSink, AudioSinkPlayback};
use bevy_ecs::prelude::*;
use bevy_time::Time;
use facetalk::Prediction;
use facetalk_core::arkit::ARKIT_NAMES;
use facetalk_core::{Motion, RigMotion};

use crate::Error;

/// What tells a [`LipSyncClip`] where it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum ClipClock {
    /// Its own playback time: it starts at 0 on the first update after the clip is added and
    /// advances by Bevy's [`Time`] (virtual time in `Update`: pausing or slowing virtual time
    /// does the same to the clip) unless [paused](LipSyncClip::pause). Start the clip together
    /// with its sound, or prefer `ClipClock::AudioOf`.
    #[default]
    Time,
    /// The playback position of the `AudioSink` on this entity (Bevy inserts it once an
    /// `AudioPlayer`'s sound has loaded and started), scaled by the sink's speed. The clip waits
    /// at its start until the sink appears, and jumps to its end when the sink goes away after
    /// playing (a `PlaybackMode::Despawn` or `Remove` sound that finished).
    #[cfg(feature = "audio")]
    AudioOf(Entity),
}

/// A clip of ARKit blendshape motion played on the entity's morph targets (and those of its
/// descendants), sampled between frames as [`RigMotion::weights_at`] does: linearly, holding the
/// first frame before the start and the last after the end.
///
/// ```
/// use facetalk_bevy::{ClipClock, LipSyncClip};
/// use facetalk_core::Motion;
///
/// let motion = Motion::new(30.0, vec!["jawOpen".into()], vec![vec![0.0], vec![1.0]])?;
/// let clip = LipSyncClip::new(&motion)?.with_clock(ClipClock::Time);
/// assert_eq!(clip.duration_secs(), 2.0 / 30.0);
/// # Ok::<(), facetalk_bevy::Error>(())
/// ```
#[derive(Component, Debug, Clone)]
pub struct LipSyncClip {
    /// The clip's frames in canonical ARKit order.
    motion: RigMotion,
    clock: ClipClock,
    elapsed: Duration,
    started: bool,
    paused: bool,
    #[cfg(feature = "audio")]
    audio_seen: bool,
    time_secs: f64,
    weights: Vec<f32>,
    dirty: bool,
}

impl LipSyncClip {
    /// A clip of `motion`, whose channels are ARKit names (any letter case), on
    /// [`ClipClock::Time`]. Channels that are not ARKit names are ignored
    /// ([`unused_channels`](Self::unused_channels)); ARKit blendshapes the motion lacks stay 0.
    pub fn new(motion: &Motion) -> Result<Self, Error> {
        motion.validate()?;
        let on_arkit = RigMotion::for_targets(motion, &ARKIT_NAMES);
        if !motion.names.is_empty() && on_arkit.unused_channels.len() == motion.names.len() {
            return Err(Error::NoArkitChannels(motion.names.join(", ")));
        }
        let motion = on_arkit;
        let mut weights = Vec::new();
        motion.weights_at(0.0, &mut weights);
        Ok(Self {
            motion,
            clock: ClipClock::Time,
            elapsed: Duration::ZERO,
            started: false,
            paused: false,
            #[cfg(feature = "audio")]
            audio_seen: false,
            time_secs: 0.0,
            weights,
            dirty: true,
        })
    }

    /// A clip of a model's prediction ([`facetalk::SpeechModel::animate`],
    /// [`facetalk::Driver::animate`]); vertex motion is refused.
    pub fn from_prediction(prediction: &Prediction) -> Result<Self, Error> {
        match prediction {
            Prediction::Blendshapes(motion) => Self::new(motion),
            _ => Err(Error::NotBlendshapes),
        }
    }

    /// The clip on `clock`.
    #[must_use]
    pub fn with_clock(mut self, clock: ClipClock) -> Self {
        self.clock = clock;
        self
    }

    /// The clock.
    pub fn clock(&self) -> ClipClock {
        self.clock
    }

    /// The time in the clip the current weights are for, in seconds.
    pub fn time_secs(&self) -> f64 {
        self.time_secs
    }

    /// The clip's length: frame count over fps.
    pub fn duration_secs(&self) -> f64 {
        self.motion.frame_count() as f64 / f64::from(self.motion.fps)
    }

    /// Whether the clock has reached the clip's end.
    pub fn is_finished(&self) -> bool {
        self.time_secs >= self.duration_secs()
    }

    /// The current weights, one per [`ARKIT_NAMES`](crate::ARKIT_NAMES) entry (empty for a clip
    /// without frames).
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// The clip's frames in canonical ARKit order, as sampled.
    pub fn rig_motion(&self) -> &RigMotion {
        &self.motion
    }

    /// The motion's channels that are not ARKit names, which drive nothing.
    pub fn unused_channels(&self) -> &[String] {
        &self.motion.unused_channels
    }

    /// Stops the own clock ([`ClipClock::Time`]) where it is; an audio clock follows its sink
    /// (pause the sink instead).
    pub fn pause(&mut self) {
        self.paused = true;
    }

    /// Lets the own clock run again.
    pub fn resume(&mut self) {
        self.paused = false;
    }

    /// Whether the own clock is paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Moves the own clock to `time_secs` (clamped at 0); the weights follow on the next update.
    pub fn seek(&mut self, time_secs: f64) {
        self.elapsed = Duration::try_from_secs_f64(time_secs.max(0.0)).unwrap_or(Duration::MAX);
        self.started = true;
        self.set_time(self.elapsed.as_secs_f64());
    }

    fn set_time(&mut self, time_secs: f64) {
        if time_secs != self.time_secs || !self.started {
            self.time_secs = time_secs;
            self.motion.weights_at(time_secs, &mut self.weights);
            self.dirty = true;
        }
        self.started = true;
    }

    /// Whether the weights changed since the last call.
    pub(crate) fn take_dirty(&mut self) -> bool {
        std::mem::take(&mut self.dirty)
    }
}

/// Advances every clip on its clock.
pub(crate) fn advance_clips(
    time: Res<Time>,
    mut clips: Query<&mut LipSyncClip>,
    #[cfg(feature = "audio")] sinks: Query<&AudioSink>,
) {
    for mut clip in &mut clips {
        let clip = &mut *clip;
        match clip.clock {
            ClipClock::Time => {
                // The first update shows the start; time runs from there.
                if clip.started && !clip.paused {
                    clip.elapsed = clip.elapsed.saturating_add(time.delta());
                }
                let t = clip.elapsed.as_secs_f64();
                clip.set_time(t);
            }
            #[cfg(feature = "audio")]
            ClipClock::AudioOf(entity) => match sinks.get(entity) {
                Ok(sink) => {
                    clip.audio_seen = true;
                    let t = sink.position().as_secs_f64() * f64::from(sink.speed());
                    clip.set_time(t);
                }
                Err(_) if clip.audio_seen => {
                    let end = clip.duration_secs();
                    clip.set_time(end);
                }
                Err(_) => clip.set_time(0.0),
            },
        }
    }
}
