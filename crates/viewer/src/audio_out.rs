//! Sound out, and the playing position that clocks the face.
//!
//! [`AudioOutput`] opens the default audio device and starts a [`Voice`] per clip; the transport
//! follows what the voice reports as heard. Without a device (none present, or the player built
//! without the `audio` cargo feature) [`AudioOutput::open`] says why and the transport runs on
//! the wall clock, with the same play, pause, loop, seek and speed behaviour.
//!
//! This module is the one place that decides: with the `audio` feature the output is the device
//! (rodio over cpal, which on Linux links ALSA); without it, a silent output with the same
//! interface that never opens, so the player builds and plays where no sound library is installed.

#[cfg(feature = "audio")]
mod device;
#[cfg(feature = "audio")]
pub use device::{AudioOutput, Voice};

#[cfg(not(feature = "audio"))]
mod silent;
#[cfg(not(feature = "audio"))]
pub use silent::{AudioOutput, Voice};
