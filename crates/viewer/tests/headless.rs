//! Headless outputs: a clip rendered to PNG frames and a contact sheet, side by side with a
//! second clip, and the command line's answers to bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use facetalk_core::Motion;
use facetalk_viewer::bench::{run_bench, run_player_bench};
use facetalk_viewer::clip::{Clip, Provenance};
use facetalk_viewer::headless::{Headless, SequenceOptions, render_sequence};
use facetalk_viewer::open::default_rig;
use facetalk_viewer::render::gpu::AdapterChoice;
use facetalk_viewer::render::{Background, OffscreenTarget, RenderSettings};
use facetalk_viewer::stage::Stage;

/// Ten frames of the jaw opening.
fn jaw_clip() -> Clip {
    let rig = default_rig().unwrap();
    let motion = Motion::new(
        10.0,
        vec!["jawOpen".into()],
        (0..10).map(|k| vec![k as f32 / 9.0]).collect(),
    )
    .unwrap();
    Clip::new("jaw", rig, motion, Provenance::RestPose)
}

#[test]
fn a_clip_renders_to_frames_and_a_contact_sheet() {
    let headless = Headless::new(AdapterChoice::Software, 1).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let clip = jaw_clip();
    let rest = Clip::rest("rest", default_rig().unwrap());
    let options = SequenceOptions {
        width: 96,
        height: 64,
        fps: None,
        out_dir: dir.path().to_path_buf(),
        video: None,
        settings: RenderSettings::default(),
    };
    let mut calls = 0;
    let report = render_sequence(&headless, &clip, Some(&rest), &options, &mut |_, _| {
        calls += 1
    })
    .unwrap();
    assert_eq!(report.frames, 10);
    assert_eq!(calls, 10);
    let first = image::open(dir.path().join("frame_00000.png"))
        .unwrap()
        .to_rgba8();
    let last = image::open(dir.path().join("frame_00009.png"))
        .unwrap()
        .to_rgba8();
    assert_eq!(first.dimensions(), (96, 64));
    // The left half (the jaw clip) changes over the clip; the right half (at rest) does not.
    let half_differs = |x0: u32, x1: u32| {
        (x0..x1).any(|x| (0..64).any(|y| first.get_pixel(x, y) != last.get_pixel(x, y)))
    };
    assert!(half_differs(0, 48), "the animated face moves");
    assert!(!half_differs(48, 96), "the face at rest stays still");
    let sheet = image::open(&report.contact_sheet).unwrap();
    assert!(sheet.width() > 96 && sheet.height() > 32);
    assert!(!dir.path().join("frame_00010.png").exists());
}

/// A single-sample target paints its background once and copies it under each frame: the
/// copy must show what drawing the gradient in the pass shows (the multisampled path, compared
/// away from the face, where every sample of a pixel is the same), and a new background must
/// replace the painted one on a target that showed another.
#[test]
fn the_painted_background_matches_the_drawn_one_and_follows_changes() {
    let (width, height) = (96, 64);
    let single = Headless::new(AdapterChoice::Software, 1).unwrap();
    let multi = Headless::new(AdapterChoice::Software, 4).unwrap();
    let rig = default_rig().unwrap();
    let draw = |headless: &Headless, target: &OffscreenTarget, background| {
        let stage = Stage::new(&headless.renderer, &headless.gpu.device, rig.clone());
        let settings = RenderSettings {
            background,
            wireframe: false,
        };
        headless
            .draw(&[&stage], target, &settings, true)
            .unwrap()
            .unwrap()
    };
    let reused = single.target(width, height).unwrap();
    let studio = draw(&single, &reused, Background::Studio);
    let light_after_studio = draw(&single, &reused, Background::Light);
    let light = draw(
        &single,
        &single.target(width, height).unwrap(),
        Background::Light,
    );
    assert_eq!(
        light_after_studio, light,
        "a changed background is repainted"
    );
    assert_ne!(studio.get_pixel(2, 2), light.get_pixel(2, 2));

    for background in [Background::Studio, Background::Light] {
        let copied = draw(&single, &single.target(width, height).unwrap(), background);
        let drawn = draw(&multi, &multi.target(width, height).unwrap(), background);
        // The face sits in the middle; the left and right eighths are background only.
        for y in 0..height {
            for x in (0..width / 8).chain(width - width / 8..width) {
                let (a, b) = (copied.get_pixel(x, y), drawn.get_pixel(x, y));
                assert!(
                    a.0.iter().zip(b.0).all(|(p, q)| p.abs_diff(q) <= 1),
                    "{background:?} at ({x}, {y}): copied {a:?}, drawn {b:?}"
                );
            }
        }
    }
}

fn viewer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_facetalk-viewer"))
}

fn samples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/samples")
}

/// Runs the viewer expecting failure; returns stderr.
fn fails(args: &[&str]) -> String {
    let out = viewer().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_input_is_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let out_arg = out.to_str().unwrap();

    let missing = fails(&["render", "/nonexistent/talk.json", "--out", out_arg]);
    assert!(missing.contains("/nonexistent/talk.json"), "{missing}");

    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "hello").unwrap();
    let unknown = fails(&["render", text.to_str().unwrap(), "--out", out_arg]);
    assert!(
        unknown.contains("notes.txt") && unknown.contains(".json"),
        "{unknown}"
    );

    let broken = dir.path().join("broken.json");
    std::fs::write(
        &broken,
        r#"{"fps": 30, "names": ["jawOpen"], "frames": [[0.1, 0.2]]}"#,
    )
    .unwrap();
    let bad = fails(&["render", broken.to_str().unwrap(), "--out", out_arg]);
    assert!(
        bad.contains("broken.json") && bad.contains("frame 0"),
        "{bad}"
    );

    let glb = dir.path().join("cut.glb");
    std::fs::write(&glb, b"glTF\x02\x00\x00\x00").unwrap();
    let cut = fails(&["render", glb.to_str().unwrap(), "--out", out_arg]);
    assert!(cut.contains("cut.glb"), "{cut}");

    // Audio for the phone-driven animator without timings says what is missing.
    let wav = dir.path().join("speech.wav");
    std::fs::copy(samples().join("hello.wav"), &wav).unwrap();
    let no_driver = fails(&[
        "render",
        wav.to_str().unwrap(),
        "--animator",
        "--out",
        out_arg,
    ]);
    assert!(
        no_driver.contains("speech.tsv") && no_driver.contains("model"),
        "{no_driver}"
    );

    let size = fails(&["render", "--size", "0x10", "--out", out_arg]);
    assert!(size.contains("0x10"), "{size}");
    let pose = fails(&["render", "--pose", "noSuchShape=1", "--out", out_arg]);
    assert!(pose.contains("noSuchShape"), "{pose}");

    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
}

#[test]
fn render_command_writes_frames_from_a_json_motion() {
    let dir = tempfile::tempdir().unwrap();
    let motion = Motion::new(
        5.0,
        vec!["jawOpen".into()],
        vec![vec![0.0], vec![0.5], vec![1.0]],
    )
    .unwrap();
    let json = dir.path().join("talk.json");
    std::fs::write(&json, motion.to_json()).unwrap();
    let out = dir.path().join("frames");
    let status = viewer()
        .args([
            "render",
            json.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--size", "48x48"])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .status()
        .unwrap();
    assert!(status.success());
    for name in ["frame_00000.png", "frame_00002.png", "contact_sheet.png"] {
        assert!(Path::new(&out.join(name)).is_file(), "{name}");
    }
}

#[test]
fn speech_alone_is_animated_by_the_built_in_model() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    std::fs::copy(samples().join("hello.wav"), &wav).unwrap();
    let out = dir.path().join("frames");
    let run = viewer()
        .args([
            "render",
            wav.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--size", "32x32"])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("built-in default") && stderr.contains("style neutral"),
        "says which model ran, in its neutral style: {stderr}"
    );
    // 3.3 s of speech at the model's 30 fps: 98 frames.
    assert!(out.join("frame_00097.png").is_file(), "{stderr}");
    assert!(!out.join("frame_00098.png").exists(), "{stderr}");
    assert!(out.join("contact_sheet.png").is_file());
}

/// `facetalk-viewer bench`'s cases run on lavapipe: the renderer's three cases, with the posing
/// timed where the case poses, and the whole player window frame by frame.
#[test]
fn the_bench_measures_every_case_and_the_player_window() {
    let headless = Headless::new(AdapterChoice::Software, 1).unwrap();
    let clip = jaw_clip();
    let cases = run_bench(&headless, &clip, &RenderSettings::default(), 64, 48, 4).unwrap();
    assert_eq!(cases.len(), 3);
    assert!(cases.iter().all(|c| c.frames == 4 && c.fps() > 0.0));
    assert!(cases[0].posing.is_zero(), "the still face is not posed");
    assert!(cases[1..].iter().all(|c| !c.posing.is_zero()));
    drop(headless);
    let player = run_player_bench(jaw_clip(), 320, 240, 3).unwrap();
    assert_eq!(player.frames, 3);
    assert!(!player.interface.is_zero() && !player.drawing.is_zero());
    assert!(player.fps() > 0.0);
}
