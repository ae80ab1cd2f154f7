//! # facetalk-viewer
//!
//! The facetalk player and its headless renderer. Data flows one way: a file or a speech run
//! becomes a [`clip::Clip`]; its motion is sampled at the playing time (`facetalk_core::RigMotion`), posed on
//! the CPU with recomputed normals ([`posing`]) and drawn by the wgpu face renderer
//! ([`render`]), the same one for the window ([`app`]) and for PNG frames, contact sheets and
//! video ([`headless`]).
//!
//! - [`open`]: `.glb`/`.gltf` animations, `.json` motions, audio;
//! - [`speech`]: speech to motion — a loaded speech model, else the phone-driven animator;
//! - [`job`]: background work with progress;
//! - [`transport`] and [`audio_out`]: playback clocked by the audio device (wall clock without
//!   one);
//! - [`stage`]: a posed face on the GPU with its camera;
//! - [`waveform`], [`recent`]: the waveform overview and the recent files;
//! - [`contact_sheet`], [`video`], [`bench`](mod@bench): headless outputs and the frame-rate
//!   benchmark.

pub mod app;
pub mod audio_out;
pub mod bench;
pub mod clip;
pub mod contact_sheet;
pub mod headless;
pub mod job;
pub mod open;
pub mod posing;
pub mod recent;
pub mod render;
pub mod speech;
pub mod stage;
pub mod transport;
pub mod video;
pub mod waveform;
