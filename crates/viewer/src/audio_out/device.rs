//! The device output (the `audio` feature): sound through the default audio device (rodio over
//! cpal), with the playing position published for the clock that the face follows.
//!
//! A [`Voice`] is a rodio source over a clip's samples that the UI starts, stops, seeks and
//! speeds through shared atomics; as it hands samples to the device it publishes how far it got
//! and when. [`Voice::heard_secs`] turns that into the position being heard now: the published
//! position less the device buffer still queued, advanced by the time since publication.

use std::num::NonZero;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use facetalk::audio::Audio;
use rodio::{ChannelCount, SampleRate, Source};

/// Frames per device buffer asked for (about 21 ms at 48 kHz).
const BUFFER_FRAMES: u32 = 1024;
/// Buffer length assumed when the device did not say.
const DEFAULT_LATENCY_SECS: f64 = 0.05;
/// Source samples between two publications of the position.
const PUBLISH_EVERY: u32 = 64;

/// The default audio device, open.
pub struct AudioOutput {
    sink: rodio::MixerDeviceSink,
    latency_secs: f64,
}

impl AudioOutput {
    /// Opens the default output device; the error says why there is no sound.
    pub fn open() -> Result<Self, String> {
        let sink = rodio::DeviceSinkBuilder::from_default_device()
            .map(|b| b.with_buffer_size(rodio::cpal::BufferSize::Fixed(BUFFER_FRAMES)))
            .and_then(|b| b.open_stream())
            .or_else(|_| rodio::DeviceSinkBuilder::open_default_sink())
            .map_err(|e| format!("no audio output ({e}); playing silently on the wall clock"))?;
        let config = sink.config();
        let latency_secs = match config.buffer_size() {
            rodio::cpal::BufferSize::Fixed(frames) => {
                f64::from(*frames) / f64::from(config.sample_rate().get())
            }
            rodio::cpal::BufferSize::Default => DEFAULT_LATENCY_SECS,
        };
        let mut sink = sink;
        sink.log_on_drop(false);
        Ok(Self { sink, latency_secs })
    }

    /// Starts a (stopped) voice over `audio`, `duration_secs` long (silence after the sound
    /// ends).
    pub fn voice(&self, audio: Arc<Audio>, duration_secs: f64) -> Voice {
        let shared = Arc::new(Shared::new());
        let rate = audio.sample_rate.max(1);
        let length = ((duration_secs * f64::from(rate)).ceil() as usize).max(audio.samples.len());
        self.sink.mixer().add(VoiceSource {
            shared: Arc::clone(&shared),
            audio,
            rate: NonZero::new(rate).unwrap_or(NonZero::<u32>::MIN),
            length: length.max(1) as f64,
            position: 0.0,
            counter: 0,
        });
        Voice {
            shared,
            rate: f64::from(rate),
            latency_secs: self.latency_secs,
        }
    }
}

/// State shared by the UI and the audio thread.
struct Shared {
    playing: AtomicBool,
    looping: AtomicBool,
    /// The voice was dropped: the source ends and the mixer removes it.
    closed: AtomicBool,
    /// Finished (reached the end without looping) since the last start.
    finished: AtomicBool,
    speed_bits: AtomicU64,
    /// A seek the source has not taken yet (sample position), or NaN.
    seek_bits: AtomicU64,
    /// The last published position (samples) and when (nanoseconds after `epoch`).
    published_bits: AtomicU64,
    published_at_nanos: AtomicU64,
    epoch: Instant,
}

impl Shared {
    fn new() -> Self {
        Self {
            playing: AtomicBool::new(false),
            looping: AtomicBool::new(false),
            closed: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            speed_bits: AtomicU64::new(1f64.to_bits()),
            seek_bits: AtomicU64::new(f64::NAN.to_bits()),
            published_bits: AtomicU64::new(0f64.to_bits()),
            published_at_nanos: AtomicU64::new(0),
            epoch: Instant::now(),
        }
    }

    fn publish(&self, position: f64) {
        self.published_bits
            .store(position.to_bits(), Ordering::Release);
        self.published_at_nanos
            .store(self.epoch.elapsed().as_nanos() as u64, Ordering::Release);
    }
}

/// The rodio source of a voice.
struct VoiceSource {
    shared: Arc<Shared>,
    audio: Arc<Audio>,
    rate: SampleRate,
    /// Playing length in samples (the samples, then silence).
    length: f64,
    /// Position in samples (fractional at speeds other than 1).
    position: f64,
    counter: u32,
}

impl Iterator for VoiceSource {
    type Item = rodio::Sample;

    fn next(&mut self) -> Option<rodio::Sample> {
        let shared = &self.shared;
        if shared.closed.load(Ordering::Relaxed) {
            return None;
        }
        let seek = f64::from_bits(shared.seek_bits.swap(f64::NAN.to_bits(), Ordering::AcqRel));
        if !seek.is_nan() {
            self.position = seek.clamp(0.0, self.length);
            shared.publish(self.position);
        }
        if !shared.playing.load(Ordering::Relaxed) {
            return Some(0.0);
        }
        let i = self.position.floor() as usize;
        let u = (self.position - i as f64) as f32;
        let at = |k: usize| self.audio.samples.get(k).copied().unwrap_or(0.0);
        let value = at(i) + u * (at(i + 1) - at(i));
        let speed = f64::from_bits(shared.speed_bits.load(Ordering::Relaxed));
        self.position += speed;
        if self.position >= self.length {
            if shared.looping.load(Ordering::Relaxed) {
                self.position -= self.length;
            } else {
                self.position = self.length;
                shared.playing.store(false, Ordering::Relaxed);
                shared.finished.store(true, Ordering::Relaxed);
            }
        }
        self.counter += 1;
        if self.counter >= PUBLISH_EVERY {
            self.counter = 0;
            shared.publish(self.position);
        }
        Some(value)
    }
}

impl Source for VoiceSource {
    fn current_span_len(&self) -> Option<usize> {
        None
    }

    fn channels(&self) -> ChannelCount {
        NonZero::<u16>::MIN
    }

    fn sample_rate(&self) -> SampleRate {
        self.rate
    }

    fn total_duration(&self) -> Option<Duration> {
        None
    }
}

/// The UI's handle on a voice; dropping it ends the voice.
pub struct Voice {
    shared: Arc<Shared>,
    rate: f64,
    latency_secs: f64,
}

impl Voice {
    /// Starts playing from `from_secs`.
    pub fn start(&self, from_secs: f64) {
        self.shared
            .seek_bits
            .store((from_secs * self.rate).to_bits(), Ordering::Release);
        self.shared.publish(from_secs * self.rate);
        self.shared.finished.store(false, Ordering::Relaxed);
        self.shared.playing.store(true, Ordering::Release);
    }

    /// Stops (the position stays).
    pub fn stop(&self) {
        self.shared.playing.store(false, Ordering::Release);
    }

    /// Sets the playback speed (1 = normal; pitch changes with it).
    pub fn set_speed(&self, speed: f64) {
        self.shared
            .speed_bits
            .store(speed.to_bits(), Ordering::Relaxed);
    }

    /// Whether the end wraps to the start.
    pub fn set_looping(&self, looping: bool) {
        self.shared.looping.store(looping, Ordering::Relaxed);
    }

    /// Whether the voice reached its end (not looping) since it was last started.
    pub fn finished(&self) -> bool {
        self.shared.finished.load(Ordering::Relaxed)
    }

    /// The position being heard at `now`, in seconds, never before `floor_secs` (where playback
    /// started) unless the voice has looped; `length_secs` is the playing length.
    pub fn heard_secs(&self, now: Instant, floor_secs: f64, length_secs: f64) -> f64 {
        let shared = &self.shared;
        let published = f64::from_bits(shared.published_bits.load(Ordering::Acquire)) / self.rate;
        let at =
            shared.epoch + Duration::from_nanos(shared.published_at_nanos.load(Ordering::Acquire));
        let speed = f64::from_bits(shared.speed_bits.load(Ordering::Relaxed));
        let since = now.saturating_duration_since(at).as_secs_f64();
        // The device still holds about one buffer of what was handed to it.
        let behind = self.latency_secs * speed;
        let heard = published - behind + since.min(self.latency_secs) * speed;
        if published < floor_secs {
            // Wrapped around the loop.
            return heard.rem_euclid(length_secs.max(1e-9));
        }
        heard.max(floor_secs).min(published)
    }
}

impl Drop for Voice {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
    }
}
