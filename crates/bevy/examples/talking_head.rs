//! The default head speaks the sample sentence: the built-in model animates
//! `assets/samples/hello.wav` offline, and the clip plays on the head's ARKit morph targets in
//! step with the sound.
//!
//! ```sh
//! cargo run -p facetalk-bevy --example talking_head --features example
//! # Headless check: 60 frames (one clip frame each), a screenshot of the last, then exit.
//! xvfb-run cargo run -p facetalk-bevy --example talking_head --features example -- \
//!     --frames 60 --screenshot head.png
//! ```
//!
//! Without a sound device the clip falls back to its own clock after a second of silence.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use bevy::asset::AssetPlugin;
use bevy::audio::AudioSink;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use bevy::time::TimeUpdateStrategy;
use facetalk::{Driver, Speech, SpeechModel, audio::load_audio_16k};
use facetalk_bevy::{ArkitBinding, ClipClock, FacetalkPlugin, LipSyncClip};

/// The repository's `assets/`, where the head and the sample live.
const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets");
const HEAD: &str = "face/default_head.glb";
const SPEECH: &str = "samples/hello.wav";

/// Command-line options.
#[derive(Resource, Clone, Debug, Default)]
struct Options {
    /// Exit after this many frames; each frame then advances time by one clip frame (1/30 s).
    frames: Option<u32>,
    /// Save the last frame here (with `--frames`).
    screenshot: Option<PathBuf>,
}

fn parse_options() -> Result<Options, String> {
    let mut options = Options::default();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--frames" => {
                let value = args.next().ok_or("--frames needs a count")?;
                let frames = value
                    .parse()
                    .map_err(|e| format!("--frames {value}: {e}"))?;
                options.frames = Some(frames);
            }
            "--screenshot" => {
                let value = args.next().ok_or("--screenshot needs a path")?;
                options.screenshot = Some(value.into());
            }
            other => {
                return Err(format!(
                    "unknown argument `{other}` (use --frames N, --screenshot PATH)"
                ));
            }
        }
    }
    if options.screenshot.is_some() && options.frames.is_none() {
        return Err("--screenshot needs --frames".into());
    }
    Ok(options)
}

/// The built-in model on the sample: the clip the head plays.
fn animate_sample() -> Result<LipSyncClip, Box<dyn std::error::Error>> {
    let path = Path::new(ASSETS).join(SPEECH);
    let audio = load_audio_16k(&path)?;
    let driver = Driver::model(Arc::new(SpeechModel::builtin()?))?;
    let speech = Speech {
        path: &path,
        audio: &audio,
    };
    let prediction = driver.animate(Some(speech), None, &mut |_, _| {})?;
    Ok(LipSyncClip::from_prediction(&prediction)?)
}

fn main() -> AppExit {
    let options = match parse_options() {
        Ok(options) => options,
        Err(message) => {
            eprintln!("talking_head: {message}");
            return AppExit::error();
        }
    };
    let clip = match animate_sample() {
        Ok(clip) => clip,
        Err(error) => {
            eprintln!("talking_head: cannot animate {SPEECH}: {error}");
            return AppExit::error();
        }
    };
    println!(
        "talking_head: {:.2} s of motion for {SPEECH}",
        clip.duration_secs()
    );

    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(AssetPlugin {
                file_path: ASSETS.into(),
                ..default()
            })
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title: "facetalk: talking head".into(),
                    resolution: (640, 640).into(),
                    ..default()
                }),
                ..default()
            }),
    )
    .add_plugins(FacetalkPlugin)
    .insert_resource(ClearColor(Color::srgb(0.12, 0.13, 0.15)))
    .insert_resource(GlobalAmbientLight {
        brightness: 300.0,
        ..default()
    })
    .insert_resource(PendingClip(Some(clip)))
    .add_systems(Startup, setup)
    .add_systems(Update, fall_back_to_own_clock);
    if let Some(frames) = options.frames {
        // One clip frame per rendered frame, whatever the renderer's speed.
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 30.0,
        )))
        .add_systems(Update, count_frames);
        println!("talking_head: {frames} frames, then exit");
    }
    app.insert_resource(options).run()
}

/// The clip, until `setup` puts it on the head.
#[derive(Resource)]
struct PendingClip(Option<LipSyncClip>);

/// The entity playing the sentence.
#[derive(Component)]
struct Voice;

fn setup(
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    options: Res<Options>,
    mut pending: ResMut<PendingClip>,
) {
    let Some(clip) = pending.0.take() else {
        return;
    };
    // Headless runs step time by hand and have no sound: the clip runs on its own clock.
    let clip = if options.frames.is_some() {
        clip
    } else {
        let voice = commands
            .spawn((
                Voice,
                AudioPlayer::new(asset_server.load(SPEECH)),
                PlaybackSettings::ONCE,
            ))
            .id();
        clip.with_clock(ClipClock::AudioOf(voice))
    };
    commands.spawn((
        WorldAssetRoot(asset_server.load(GltfAssetLabel::Scene(0).from_asset(HEAD))),
        clip,
    ));
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.12, 0.03, 0.5).looking_at(Vec3::new(0.0, 0.0, 0.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 6_000.0,
            ..default()
        },
        Transform::from_xyz(1.0, 1.5, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        PointLight {
            intensity: 40_000.0,
            ..default()
        },
        Transform::from_xyz(-0.6, 0.2, 0.6),
    ));
}

/// Without a sound device no `AudioSink` ever appears: after a second, play on the clip's own
/// clock instead.
fn fall_back_to_own_clock(
    time: Res<Time<Real>>,
    voices: Query<Has<AudioSink>, With<Voice>>,
    mut clips: Query<&mut LipSyncClip>,
    mut done: Local<bool>,
) {
    if *done || time.elapsed_secs() < 1.0 {
        return;
    }
    *done = true;
    if voices.iter().any(|playing| !playing) {
        warn!("no sound device: the clip plays on its own clock");
        for mut clip in &mut clips {
            *clip = clip.clone().with_clock(ClipClock::Time);
            clip.seek(0.0);
        }
    }
}

/// Counts frames in `--frames` runs; takes the screenshot and exits.
fn count_frames(
    mut commands: Commands,
    options: Res<Options>,
    mut frame: Local<u32>,
    mut exit: MessageWriter<AppExit>,
    clips: Query<&LipSyncClip>,
    faces: Query<(&MorphWeights, &ArkitBinding)>,
) {
    let Some(frames) = options.frames else {
        return;
    };
    *frame += 1;
    if *frame == frames {
        for clip in &clips {
            println!(
                "talking_head: frame {frames}, clip at {:.3} s",
                clip.time_secs()
            );
        }
        for (weights, binding) in &faces {
            let jaw = binding
                .target_names()
                .iter()
                .position(|n| n == "jawOpen")
                .and_then(|i| weights.weights().get(i));
            println!(
                "talking_head: {} of {} targets bound to ARKit, jawOpen = {jaw:?}",
                binding.target_names().len() - binding.unmatched_targets().len(),
                weights.weights().len(),
            );
        }
        match &options.screenshot {
            Some(path) => {
                commands
                    .spawn(Screenshot::primary_window())
                    .observe(save_to_disk(path.clone()))
                    .observe(
                        |_: On<ScreenshotCaptured>, mut exit: MessageWriter<AppExit>| {
                            exit.write(AppExit::Success);
                        },
                    );
            }
            None => {
                exit.write(AppExit::Success);
            }
        }
    } else if *frame > frames + 120 {
        eprintln!("talking_head: the screenshot never came");
        exit.write(AppExit::error());
    }
}
