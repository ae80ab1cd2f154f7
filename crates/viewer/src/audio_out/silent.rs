//! The silent output (the player built without the `audio` feature): the same interface as the
//! device output, but it never opens, so there are no voices and the transport plays on the wall
//! clock.

use std::sync::Arc;
use std::time::Instant;

use facetalk::audio::Audio;

/// No audio device: the player was built without sound. It cannot be opened, so none exists.
pub enum AudioOutput {}

impl AudioOutput {
    /// Says that this build has no sound (the transport then runs on the wall clock).
    pub fn open() -> Result<Self, String> {
        Err(
            "built without sound (cargo feature `audio`); playing silently on the wall clock"
                .into(),
        )
    }

    /// Never called: there is no output to start a voice on.
    pub fn voice(&self, _audio: Arc<Audio>, _duration_secs: f64) -> Voice {
        match *self {}
    }
}

/// A voice of the silent output: none exists.
pub enum Voice {}

impl Voice {
    /// Starts playing from `from_secs`.
    pub fn start(&self, _from_secs: f64) {
        match *self {}
    }

    /// Stops (the position stays).
    pub fn stop(&self) {
        match *self {}
    }

    /// Sets the playback speed.
    pub fn set_speed(&self, _speed: f64) {
        match *self {}
    }

    /// Whether the end wraps to the start.
    pub fn set_looping(&self, _looping: bool) {
        match *self {}
    }

    /// Whether the voice reached its end since it was last started.
    pub fn finished(&self) -> bool {
        match *self {}
    }

    /// The position being heard at `now`, in seconds.
    pub fn heard_secs(&self, _now: Instant, _floor_secs: f64, _length_secs: f64) -> f64 {
        match *self {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::Transport;
    use std::time::Duration;

    #[test]
    fn a_silent_build_plays_on_the_wall_clock() {
        let error = AudioOutput::open()
            .err()
            .expect("a silent build opens no output");
        assert!(
            error.contains("`audio`"),
            "the reason names the feature: {error}"
        );

        // What the player does with the output it got: no voice, so the wall clock.
        let audio = Arc::new(Audio {
            samples: vec![0.0; 16_000],
            sample_rate: 16_000,
        });
        let voice = AudioOutput::open()
            .ok()
            .map(|output| output.voice(audio, 1.0));
        let mut transport = Transport::new(1.0, voice);
        assert!(!transport.audio_clocked());

        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        transport.set_looping(true);
        transport.play(t0);
        assert!((transport.time(at(0.25)) - 0.25).abs() < 1e-9);
        assert!((transport.time(at(1.5)) - 0.5).abs() < 1e-9, "loops");
        transport.pause(at(1.5));
        assert!(
            (transport.time(at(9.0)) - 0.5).abs() < 1e-9,
            "holds while paused"
        );
    }
}
