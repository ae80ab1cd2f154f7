//! Headless: Bevy's `MinimalPlugins` and the plugin, on a world without a renderer, stepped with
//! a manual clock. The morph weights must follow a known clip frame by frame, exactly as
//! `RigMotion::weights_at` samples it, and a live session on the built-in model must deliver
//! and apply its frames.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy::MinimalPlugins;
use bevy::app::App;
use bevy::time::TimeUpdateStrategy;
use bevy_asset::{AssetApp, AssetPlugin, Assets, RenderAssetUsages};
use bevy_ecs::prelude::*;
use bevy_mesh::morph::MorphWeights;
use bevy_mesh::{Mesh, PrimitiveTopology};
use facetalk::SpeechModel;
use facetalk::audio::load_audio_16k;
use facetalk_bevy::{ArkitBinding, FacetalkPlugin, LipSyncClip, LiveLipSync, MorphTargetNames};
use facetalk_core::{Motion, RigMotion};

/// The avatar's targets, and the clip channel each one must show (`None`: not ARKit).
const TARGETS: [(&str, Option<&str>); 7] = [
    ("JawOpen", Some("jawOpen")),
    ("myCustomTarget", None),
    ("mouthclose", Some("mouthClose")),
    ("eyeBlink_L", Some("eyeBlinkLeft")),
    ("blendShape1.mouthSmileRight", Some("mouthSmileRight")),
    ("tongueOut", Some("tongueOut")), // ARKit, but absent from the clip: 0
    ("Wrinkles", None),
];

/// A clip whose every frame and channel differ, in Live Link's PascalCase for some channels, with
/// a channel no avatar has.
fn clip() -> Motion {
    let names = [
        "jawOpen",
        "MouthClose",
        "eyeBlinkLeft",
        "mouthSmileRight",
        "notArkit",
    ];
    let frames = (0..24)
        .map(|t| {
            (0..names.len())
                .map(|c| (((t * 7 + c * 13) % 17) as f32 / 16.0 * 0.9 + 0.05 * c as f32).min(1.0))
                .collect()
        })
        .collect();
    Motion::new(30.0, names.iter().map(|n| n.to_string()).collect(), frames).unwrap()
}

fn app(step: Duration) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), FacetalkPlugin))
        .init_asset::<Mesh>()
        .insert_resource(TimeUpdateStrategy::ManualDuration(step));
    app
}

fn weights(app: &App, entity: Entity) -> Vec<f32> {
    app.world()
        .get::<MorphWeights>(entity)
        .expect("morph weights")
        .weights()
        .to_vec()
}

/// The avatar: a root with the driver, a child mesh entity whose target names come from its
/// mesh (as Bevy's glTF loader sets them), and a grandchild named by `MorphTargetNames`.
struct Avatar {
    root: Entity,
    child: Entity,
    grandchild: Entity,
    stranger: Entity,
}

fn spawn_avatar(app: &mut App, driver: impl Bundle) -> Avatar {
    let names: Vec<String> = TARGETS.iter().map(|(n, _)| n.to_string()).collect();
    let mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_morph_target_names(names.clone());
    let handle = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let world = app.world_mut();
    let root = world.spawn(driver).id();
    let zeros = vec![0.0; TARGETS.len()];
    let child = world
        .spawn((
            MorphWeights::new(zeros.clone(), Some(handle.clone())).unwrap(),
            ChildOf(root),
        ))
        .id();
    let grandchild = world
        .spawn((
            MorphWeights::new(zeros.clone(), None).unwrap(),
            MorphTargetNames(names),
            ChildOf(child),
        ))
        .id();
    // Outside the driven hierarchy: nothing may touch it.
    let stranger = world
        .spawn(MorphWeights::new(zeros, Some(handle)).unwrap())
        .id();
    Avatar {
        root,
        child,
        grandchild,
        stranger,
    }
}

#[test]
fn morph_weights_follow_a_clip_frame_by_frame() {
    let motion = clip();
    // What the weights must be: the clip laid onto the targets by name, sampled by RigMotion.
    let expected_channels: Vec<&str> = TARGETS
        .iter()
        .map(|(name, channel)| channel.unwrap_or(name))
        .collect();
    let (frames, _) = motion.remap(&expected_channels);
    let reference = RigMotion {
        fps: motion.fps,
        frames,
        unused_channels: Vec::new(),
    };

    // 7 ms steps: never on a frame boundary, so most updates land between two frames.
    let step = Duration::from_millis(7);
    let mut app = app(step);
    let avatar = spawn_avatar(&mut app, LipSyncClip::new(&motion).unwrap());

    let mut expected = Vec::new();
    let mut between_frames = 0;
    for update in 0..130u32 {
        app.update();
        let clip = app.world().get::<LipSyncClip>(avatar.root).unwrap();
        // The first update shows the start; each later one advances by one step.
        let t = (step * update).as_secs_f64();
        assert_eq!(clip.time_secs(), t, "clip time at update {update}");
        reference.weights_at(t, &mut expected);
        let fraction = t * 30.0 - (t * 30.0).floor();
        if fraction > 0.05 && t < motion.duration_secs() as f64 {
            between_frames += 1;
        }
        for entity in [avatar.child, avatar.grandchild] {
            assert_eq!(
                weights(&app, entity),
                expected,
                "update {update}, t = {t:.3} s"
            );
        }
        assert_eq!(clip.is_finished(), t >= 24.0 / 30.0, "update {update}");
    }
    assert!(
        between_frames > 80,
        "{between_frames} updates between frames"
    );
    assert!(
        expected
            .iter()
            .enumerate()
            .all(|(i, &w)| match TARGETS[i].1 {
                Some("tongueOut") | None => w == 0.0,
                Some(_) => w > 0.0,
            }),
        "the clip drives the ARKit targets it has: {expected:?}"
    );
    // Past the end the last frame holds; targets outside the hierarchy were never touched.
    let last = reference.frames.last().unwrap();
    assert_eq!(&weights(&app, avatar.child), last);
    assert_eq!(weights(&app, avatar.stranger), vec![0.0; TARGETS.len()]);

    let binding = app.world().get::<ArkitBinding>(avatar.child).unwrap();
    assert_eq!(
        binding.unmatched_targets(),
        ["myCustomTarget".to_string(), "Wrinkles".to_string()]
    );
    let clip = app.world().get::<LipSyncClip>(avatar.root).unwrap();
    assert_eq!(clip.unused_channels(), ["notArkit".to_string()]);
}

#[test]
fn non_arkit_targets_keep_their_value() {
    let motion = clip();
    let mut app = app(Duration::from_millis(10));
    let avatar = spawn_avatar(&mut app, LipSyncClip::new(&motion).unwrap());
    for _ in 0..5 {
        app.update();
    }
    // Something else (an animation, a game system) sets a custom target: the plugin leaves it.
    app.world_mut()
        .get_mut::<MorphWeights>(avatar.child)
        .unwrap()
        .weights_mut()[1] = 0.5;
    for _ in 0..5 {
        app.update();
        let w = weights(&app, avatar.child);
        assert_eq!(w[1], 0.5);
        assert_eq!(w[6], 0.0);
        assert_eq!(weights(&app, avatar.grandchild)[1], 0.0);
    }
}

#[test]
fn a_paused_clip_holds_and_a_seek_jumps() {
    let motion = clip();
    let step = Duration::from_millis(10);
    let mut app = app(step);
    let avatar = spawn_avatar(&mut app, LipSyncClip::new(&motion).unwrap());
    for _ in 0..11 {
        app.update();
    }
    let held = weights(&app, avatar.child);
    app.world_mut()
        .get_mut::<LipSyncClip>(avatar.root)
        .unwrap()
        .pause();
    for _ in 0..5 {
        app.update();
    }
    let clip = app.world().get::<LipSyncClip>(avatar.root).unwrap();
    assert!(
        (clip.time_secs() - 0.1).abs() < 1e-12,
        "{}",
        clip.time_secs()
    );
    assert_eq!(weights(&app, avatar.child), held);

    let mut clip = app.world_mut().get_mut::<LipSyncClip>(avatar.root).unwrap();
    clip.seek(0.5);
    clip.resume();
    app.update();
    let clip = app.world().get::<LipSyncClip>(avatar.root).unwrap();
    assert!(
        (clip.time_secs() - 0.51).abs() < 1e-9,
        "{}",
        clip.time_secs()
    );
    let mut arkit = Vec::new();
    clip.rig_motion().weights_at(clip.time_secs(), &mut arkit);
    let jaw = facetalk_core::arkit::index_of("jawOpen").unwrap();
    assert_eq!(weights(&app, avatar.child)[0], arkit[jaw]);
}

#[test]
fn a_clip_without_arkit_channels_is_refused() {
    let motion = Motion::new(30.0, vec!["smirk".into()], vec![vec![1.0]]).unwrap();
    let err = LipSyncClip::new(&motion).unwrap_err().to_string();
    assert!(err.contains("smirk"), "{err}");
}

#[test]
fn a_live_session_on_the_built_in_model_drives_the_face() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let audio = load_audio_16k(&root.join("assets/samples/hello.wav")).unwrap();
    assert_eq!(audio.sample_rate, 16_000);
    // The first 1.5 s of the sentence.
    let samples = &audio.samples[..24_000];
    let model = Arc::new(SpeechModel::builtin().unwrap());
    let live = LiveLipSync::from_model(Arc::clone(&model), 16_000).unwrap();
    assert!(
        (live.lookahead_ms() - 165.8).abs() < 1.0,
        "{}",
        live.lookahead_ms()
    );
    let jaw_channel = live.names().iter().position(|n| n == "jawOpen").unwrap();

    // The offline run of the same audio: the frames a live session must deliver.
    let offline = {
        let mut session = model.session(&model.style(None).unwrap(), 16_000).unwrap();
        let mut frames = session.push(samples).unwrap();
        frames.extend(session.finish().unwrap());
        frames
    };
    assert_eq!(offline.len(), 45);

    let mut app = app(Duration::from_micros(33_333));
    let feed = live.feed();
    let avatar = spawn_avatar(&mut app, live);
    let started = Instant::now();
    let mut fed = 0;
    let mut shown = Vec::new();
    loop {
        // About one video frame of audio per update, at the pace a microphone delivers it (fed
        // faster, the audio would all be in before the first frames are done, and a slow build
        // would show only a few of them).
        if fed < samples.len() {
            let next = (fed + 533).min(samples.len());
            feed.push(&samples[fed..next]);
            fed = next;
            if fed == samples.len() {
                feed.finish();
            }
            let due = started + Duration::from_secs_f64(fed as f64 / 16_000.0);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        app.update();
        let live = app.world().get::<LiveLipSync>(avatar.root).unwrap();
        assert!(live.last_error().is_none(), "{:?}", live.last_error());
        if let Some(frame) = live.latest_frame() {
            // The newest final frame is the one on the face, and it is the offline frame.
            assert_eq!(frame.weights, offline[frame.index].weights);
            let w = weights(&app, avatar.child);
            assert_eq!(w[0], frame.weights[jaw_channel], "frame {}", frame.index);
            assert_eq!(w[1], 0.0, "a custom target stays 0");
            assert_eq!(weights(&app, avatar.grandchild), w);
            shown.push(frame.index);
        }
        if live.is_finished() {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the live session did not finish: {} frames",
            live.frames_received()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let live = app.world().get::<LiveLipSync>(avatar.root).unwrap();
    assert_eq!(live.frames_received(), offline.len());
    assert_eq!(live.latest_frame().map(|f| f.index), Some(44));
    shown.dedup();
    assert!(shown.len() > 5, "frames shown: {shown:?}");
    assert!(shown.windows(2).all(|w| w[0] < w[1]), "in order: {shown:?}");
    let max_jaw = offline
        .iter()
        .map(|f| f.weights[jaw_channel])
        .fold(0.0, f32::max);
    assert!(max_jaw > 0.1, "speech opens the jaw: {max_jaw}");
    assert_eq!(weights(&app, avatar.stranger), vec![0.0; TARGETS.len()]);
}
