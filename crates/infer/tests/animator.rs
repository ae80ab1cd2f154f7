//! Behaviour of the phone-driven animator on realistic phone sequences.

use facetalk::animator::{
    AnimatorError, Phone, PhoneSegment, Prosody, STYLE_PRESETS, SegmentProblem, Style,
    animate_phones, parse_phone_tsv,
};
use facetalk_core::Motion;
use facetalk_core::arkit::index_of;

/// Leading and trailing silence of the test utterances, in seconds.
const EDGE_SILENCE: f64 = 0.3;

/// Segments for `(label, duration)` pairs, back to back after a leading silence and followed by a
/// trailing one. Labels are ARPAbet with stress digits.
fn utterance(phones: &[(&str, f64)]) -> Vec<PhoneSegment> {
    let mut t = 0.0;
    let mut out = Vec::new();
    let mut push = |label: &str, duration: f64| {
        let (phone, stress) = Phone::parse_label(label).expect("known label");
        out.push(PhoneSegment {
            phone,
            stress,
            start_secs: t,
            end_secs: t + duration,
        });
        t += duration;
    };
    push("sil", EDGE_SILENCE);
    for &(label, duration) in phones {
        push(label, duration);
    }
    push("sil", EDGE_SILENCE);
    out
}

/// Realistic sentences with plausible phone durations (seconds).
fn sentences() -> Vec<(&'static str, Vec<PhoneSegment>)> {
    vec![
        (
            "bob met my mom",
            utterance(&[
                ("B", 0.07),
                ("AA1", 0.16),
                ("B", 0.06),
                ("M", 0.07),
                ("EH1", 0.11),
                ("T", 0.06),
                ("M", 0.07),
                ("AY1", 0.17),
                ("M", 0.08),
                ("AA1", 0.15),
                ("M", 0.1),
            ]),
        ),
        (
            "the map of paper boats",
            utterance(&[
                ("DH", 0.04),
                ("AH0", 0.05),
                ("M", 0.07),
                ("AE1", 0.15),
                ("P", 0.08),
                ("AH0", 0.05),
                ("V", 0.05),
                ("P", 0.07),
                ("EY1", 0.13),
                ("P", 0.07),
                ("ER0", 0.08),
                ("B", 0.06),
                ("OW1", 0.17),
                ("T", 0.06),
                ("S", 0.1),
            ]),
        ),
        (
            "a bomb, pause, maybe",
            utterance(&[
                ("AH0", 0.06),
                ("B", 0.05),
                ("AA1", 0.18),
                ("M", 0.09),
                ("sil", 0.4),
                ("M", 0.07),
                ("EY1", 0.14),
                ("B", 0.06),
                ("IY0", 0.12),
            ]),
        ),
        (
            "AA B AA at a quick rate",
            utterance(&[
                ("AA1", 0.12),
                ("B", 0.04),
                ("AA1", 0.12),
                ("P", 0.03),
                ("AA0", 0.1),
            ]),
        ),
        (
            "five fine vans",
            utterance(&[
                ("F", 0.09),
                ("AY1", 0.18),
                ("V", 0.06),
                ("F", 0.08),
                ("AY1", 0.17),
                ("N", 0.06),
                ("V", 0.06),
                ("AE1", 0.16),
                ("N", 0.06),
                ("Z", 0.09),
            ]),
        ),
    ]
}

fn w(motion: &Motion, name: &str, t: f64) -> f32 {
    let channel = index_of(name).expect("ARKit name");
    let frame = (t * f64::from(motion.fps)).round() as usize;
    motion.frames[frame.min(motion.frames.len() - 1)][channel]
}

fn mid(segment: &PhoneSegment) -> f64 {
    0.5 * (segment.start_secs + segment.end_secs)
}

fn animate(segments: &[PhoneSegment], style: &Style) -> Motion {
    animate_phones(segments, None, style, 30.0, 7).expect("valid input")
}

/// `(prosody fps)` loudness track that is loud throughout, to push amplitude to its maximum.
fn loud_prosody(secs: f64) -> Prosody {
    let frames = (secs * 100.0) as usize + 2;
    Prosody {
        fps: 100.0,
        loudness: vec![1.0; frames],
        pitch_hz: vec![],
    }
}

const MOUTH: [&str; 6] = [
    "jawOpen",
    "mouthClose",
    "mouthPucker",
    "mouthFunnel",
    "mouthStretchLeft",
    "mouthLowerDownLeft",
];

#[test]
fn bilabials_close_the_lips_in_every_style() {
    let closes = |motion: &Motion, segments: &[PhoneSegment], label: &str| {
        for s in segments
            .iter()
            .filter(|s| matches!(s.phone, Phone::P | Phone::B | Phone::M))
        {
            let t = mid(s);
            let close = w(motion, "mouthClose", t);
            let jaw = w(motion, "jawOpen", t);
            // Sealed: mouthClose cancels what the jaw still opens, to within 0.02 of jawOpen
            // (about 0.7 mm of lip gap on the default head, where jawOpen = 1 parts them 35 mm).
            assert!(
                jaw - close <= 0.02 && close <= jaw + 1e-6 && jaw <= 0.08,
                "{label}: {} at {t:.3}s: mouthClose {close}, jawOpen {jaw}",
                s.phone
            );
            assert!(w(motion, "mouthPressLeft", t) >= 0.2, "{label}");
        }
    };
    for (text, segments) in sentences() {
        for name in STYLE_PRESETS {
            let style = Style::preset(name).unwrap();
            closes(
                &animate(&segments, &style),
                &segments,
                &format!("{text} / {name}"),
            );
            // Loud speech opens the vowels wider but never the closures.
            let end = segments.last().unwrap().end_secs;
            let loud =
                animate_phones(&segments, Some(&loud_prosody(end)), &style, 60.0, 1).unwrap();
            closes(&loud, &segments, &format!("{text} / {name} / loud"));
        }
    }
}

#[test]
fn open_vowels_do_open_between_bilabials() {
    let segments = &sentences()[0].1; // bob met my mom
    let motion = animate(segments, &Style::neutral());
    for s in segments.iter().filter(|s| s.phone == Phone::Aa) {
        let jaw = w(&motion, "jawOpen", mid(s));
        let close = w(&motion, "mouthClose", mid(s));
        assert!(
            jaw > 0.4 && close < 0.15,
            "AA at {}: jaw {jaw}, close {close}",
            mid(s)
        );
    }
}

#[test]
fn labiodentals_tuck_the_lower_lip() {
    let (text, segments) = &sentences()[4];
    for name in STYLE_PRESETS {
        let motion = animate(segments, &Style::preset(name).unwrap());
        for s in segments
            .iter()
            .filter(|s| matches!(s.phone, Phone::F | Phone::V))
        {
            let t = mid(s);
            let roll = w(&motion, "mouthRollLower", t);
            let jaw = w(&motion, "jawOpen", t);
            let down = w(&motion, "mouthLowerDownLeft", t);
            assert!(
                roll > 0.4 && jaw < 0.15 && down < 0.05,
                "{text} / {name}: {} at {t}: roll {roll}, jaw {jaw}, lowerDown {down}",
                s.phone
            );
        }
    }
}

#[test]
fn rounded_sounds_pucker_and_rounding_is_anticipated() {
    let strew = utterance(&[
        ("DH", 0.04),
        ("AH0", 0.06),
        ("S", 0.1),
        ("T", 0.05),
        ("R", 0.06),
        ("UW1", 0.2),
    ]);
    let stree = utterance(&[
        ("DH", 0.04),
        ("AH0", 0.06),
        ("S", 0.1),
        ("T", 0.05),
        ("R", 0.06),
        ("IY1", 0.2),
    ]);
    let style = Style::neutral();
    let (a, b) = (animate(&strew, &style), animate(&stree, &style));
    let vowel_start = strew[6].start_secs;
    // The vowel itself.
    let uw = mid(&strew[6]);
    assert!(w(&a, "mouthPucker", uw) > 0.55 && w(&a, "mouthFunnel", uw) > 0.25);
    // IY spreads, UW rounds.
    assert!(w(&b, "mouthStretchLeft", uw) > w(&a, "mouthStretchLeft", uw) + 0.2);
    assert!(w(&a, "mouthPucker", uw) > w(&b, "mouthPucker", uw) + 0.4);
    // 100 ms and more before the vowel (in the T, and at the end of the S) the lips already round.
    for lead in [0.1, 0.13] {
        let t = vowel_start - lead;
        let (round, spread) = (w(&a, "mouthPucker", t), w(&b, "mouthPucker", t));
        assert!(
            round > spread + 0.15,
            "{lead} s before UW: pucker {round} vs {spread} before IY"
        );
    }
    // But not 300 ms before.
    let t = vowel_start - 0.3;
    assert!((w(&a, "mouthPucker", t) - w(&b, "mouthPucker", t)).abs() < 0.05);

    let we_who = utterance(&[("W", 0.07), ("IY1", 0.12), ("HH", 0.06), ("UW1", 0.15)]);
    let m = animate(&we_who, &style);
    assert!(w(&m, "mouthPucker", mid(&we_who[1])) > 0.5);
    assert!(w(&m, "mouthPucker", mid(&we_who[4])) > 0.55);
    let go = utterance(&[("G", 0.06), ("OW1", 0.2)]);
    let m = animate(&go, &style);
    assert!(w(&m, "mouthFunnel", mid(&go[2])) > 0.3 && w(&m, "mouthPucker", mid(&go[2])) > 0.3);
}

#[test]
fn jaw_opens_by_vowel_height() {
    let jaw = |vowel: &str| {
        let segments = utterance(&[("T", 0.06), (vowel, 0.15), ("T", 0.06)]);
        w(
            &animate(&segments, &Style::neutral()),
            "jawOpen",
            mid(&segments[2]),
        )
    };
    let (aa, eh, iy) = (jaw("AA1"), jaw("EH1"), jaw("IY1"));
    assert!(
        aa > 0.5 && aa > eh + 0.15 && eh > iy + 0.1,
        "{aa} {eh} {iy}"
    );
    assert!(jaw("AE1") > 0.45 && jaw("AO1") > 0.45 && jaw("AH1") > jaw("UW1") + 0.1);
}

#[test]
fn silence_relaxes_to_a_neutral_closed_mouth() {
    let segments = utterance(&[
        ("HH", 0.06),
        ("AA1", 0.2),
        ("sil", 1.0),
        ("W", 0.06),
        ("AE1", 0.18),
        ("T", 0.08),
    ]);
    let end = segments.last().unwrap().end_secs;
    for name in STYLE_PRESETS {
        let style = Style::preset(name).unwrap();
        let motion = animate_phones(&segments, Some(&loud_prosody(end)), &style, 30.0, 3).unwrap();
        let quiet = |t: f64, label: &str| {
            for channel in MOUTH.iter().chain(&["mouthSmileLeft", "mouthSmileRight"]) {
                let v = w(&motion, channel, t);
                assert!(v < 0.05, "{name}: {channel} = {v} at {label}");
            }
        };
        quiet(0.0, "start");
        quiet(end, "end");
        quiet(mid(&segments[3]), "long pause");
        assert_eq!(motion.frames.len(), (end * 30.0).ceil() as usize + 1);
    }
}

#[test]
fn determinism_and_seeds() {
    let segments = &sentences()[1].1;
    let style = Style::neutral();
    let a = animate_phones(segments, None, &style, 30.0, 11).unwrap();
    let b = animate_phones(segments, None, &style, 30.0, 11).unwrap();
    assert_eq!(a, b);
    let long = speech(20.0);
    let blinks = |seed| {
        let m = animate_phones(&long, None, &style, 30.0, seed).unwrap();
        m.frames
            .iter()
            .map(|f| f[index_of("eyeBlinkLeft").unwrap()])
            .collect::<Vec<_>>()
    };
    assert_ne!(blinks(1), blinks(2));
    // Seeds change the upper face, not what the mouth says.
    let m1 = animate_phones(&long, None, &style, 30.0, 1).unwrap();
    let m2 = animate_phones(&long, None, &style, 30.0, 2).unwrap();
    let jaw = index_of("jawOpen").unwrap();
    for (f1, f2) in m1.frames.iter().zip(&m2.frames) {
        assert_eq!(f1[jaw], f2[jaw]);
    }
}

/// Continuous speech with a pause every few words, `secs` long: cycles through syllables.
fn speech(secs: f64) -> Vec<PhoneSegment> {
    let words: [&[(&str, f64)]; 6] = [
        &[("B", 0.07), ("AA1", 0.16), ("B", 0.06)],
        &[("M", 0.07), ("EH1", 0.11), ("T", 0.06)],
        &[("F", 0.08), ("AY1", 0.17), ("V", 0.06)],
        &[("sil", 0.35)],
        &[("S", 0.1), ("T", 0.05), ("R", 0.06), ("UW1", 0.18)],
        &[("DH", 0.04), ("AH0", 0.05), ("sp", 0.05)],
    ];
    let mut out = Vec::new();
    let mut t = 0.0;
    'outer: for word in words.iter().cycle() {
        for &(label, duration) in *word {
            if t + duration > secs {
                break 'outer;
            }
            let (phone, stress) = Phone::parse_label(label).unwrap();
            out.push(PhoneSegment {
                phone,
                stress,
                start_secs: t,
                end_secs: t + duration,
            });
            t += duration;
        }
    }
    out
}

/// Blinks as (start, duration) from eyeBlinkLeft runs above a small threshold.
fn blinks(motion: &Motion) -> Vec<(f64, f64)> {
    let channel = index_of("eyeBlinkLeft").unwrap();
    let dt = 1.0 / f64::from(motion.fps);
    let mut out = Vec::new();
    let mut run: Option<(usize, f32)> = None;
    for (k, frame) in motion.frames.iter().enumerate() {
        let v = frame[channel];
        match (&mut run, v > 0.01) {
            (Some((_, peak)), true) => *peak = peak.max(v),
            (None, true) => run = Some((k, v)),
            (Some((start, peak)), false) => {
                if *peak > 0.5 {
                    out.push((*start as f64 * dt, (k - *start) as f64 * dt));
                }
                run = None;
            }
            (None, false) => {}
        }
    }
    out
}

#[test]
fn blink_rate_and_duration_over_a_minute() {
    let segments = speech(60.0);
    for name in STYLE_PRESETS {
        let style = Style::preset(name).unwrap();
        for seed in 0..3 {
            let motion = animate_phones(&segments, None, &style, 100.0, seed).unwrap();
            let found = blinks(&motion);
            let per_minute = found.len() as f64 * 60.0 / motion.duration_secs() as f64;
            assert!(
                (10.0..=25.0).contains(&per_minute)
                    && (per_minute - f64::from(style.blink_rate)).abs() <= 2.0,
                "{name}/{seed}: {per_minute} blinks per minute for a rate of {}",
                style.blink_rate
            );
            for (start, duration) in found {
                assert!(
                    (0.1..=0.4).contains(&duration),
                    "{name}/{seed}: blink at {start} lasts {duration}"
                );
            }
            let right = index_of("eyeBlinkRight").unwrap();
            assert!(motion.frames.iter().any(|f| f[right] > 0.8));
        }
    }
}

#[test]
fn weights_stay_in_range_for_random_input() {
    // A small fixed-seed generator for the property test (independent of the animator's).
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..150 {
        let mut segments = Vec::new();
        let mut t = next() * 0.5;
        for _ in 0..(next() * 40.0) as usize {
            let phone = Phone::ALL[(next() * Phone::ALL.len() as f64) as usize];
            let duration = match next() {
                x if x < 0.1 => 0.0,
                x if x < 0.2 => next() * 0.02,
                x if x < 0.9 => 0.03 + next() * 0.2,
                _ => next() * 1.5,
            };
            let stress = (phone.is_vowel() && next() < 0.5).then(|| (next() * 3.0) as u8);
            segments.push(PhoneSegment {
                phone,
                stress,
                start_secs: t,
                end_secs: t + duration,
            });
            t += duration + if next() < 0.2 { next() * 0.3 } else { 0.0 };
        }
        let style = if next() < 0.5 {
            Style::from_seed(case)
        } else {
            Style::preset(STYLE_PRESETS[case as usize % STYLE_PRESETS.len()]).unwrap()
        };
        let fps = [24.0, 25.0, 30.0, 60.0, 100.0][case as usize % 5];
        let prosody = (next() < 0.5).then(|| Prosody {
            fps: 50.0,
            loudness: (0..(t * 50.0) as usize).map(|_| next() as f32).collect(),
            pitch_hz: (0..(t * 50.0) as usize)
                .map(|_| {
                    if next() < 0.3 {
                        0.0
                    } else {
                        80.0 + 200.0 * next() as f32
                    }
                })
                .collect(),
        });
        let motion = animate_phones(&segments, prosody.as_ref(), &style, fps, case).unwrap();
        motion.validate().unwrap();
        let end = segments.last().map_or(0.0, |s| s.end_secs);
        assert_eq!(
            motion.frames.len(),
            (end * f64::from(fps) - 1e-9).ceil().max(0.0) as usize + 1
        );
        assert_eq!(motion.names.len(), 52);
        for frame in &motion.frames {
            assert!(
                frame
                    .iter()
                    .all(|w| w.is_finite() && (0.0..=1.0).contains(w))
            );
        }
        // The closure guarantee holds for any neighbours, durations and frame rate.
        for s in segments
            .iter()
            .filter(|s| matches!(s.phone, Phone::P | Phone::B | Phone::M))
        {
            let (close, jaw) = (
                w(&motion, "mouthClose", mid(s)),
                w(&motion, "jawOpen", mid(s)),
            );
            assert!(
                jaw - close <= 0.02 && close <= jaw + 1e-6 && jaw <= 0.1,
                "case {case}: {s:?}: {close} {jaw}"
            );
        }
    }
}

#[test]
fn tsv_input_animates_and_errors_are_reported() {
    let text = "# bob\n0\t0.3\tsil\n0.3\t0.37\tB\n0.37\t0.53\tAA1\n0.53\t0.6\tb\n0.6\t0.9\tsp\n";
    let segments = parse_phone_tsv(text).unwrap();
    let motion = animate(&segments, &Style::neutral());
    let (close, jaw) = (
        w(&motion, "mouthClose", 0.335),
        w(&motion, "jawOpen", 0.335),
    );
    assert!(jaw < 0.08 && jaw - close <= 0.02);
    assert!(w(&motion, "mouthPressLeft", 0.335) > 0.2);
    assert!(w(&motion, "jawOpen", 0.45) > 0.45);

    let bad = [PhoneSegment::new(Phone::Aa, 0.2, 0.1)];
    assert!(matches!(
        animate_phones(&bad, None, &Style::neutral(), 30.0, 0),
        Err(AnimatorError::Segment {
            index: 0,
            problem: SegmentProblem::EndBeforeStart { .. }
        })
    ));
    assert!(matches!(
        animate_phones(&segments, None, &Style::neutral(), 0.0, 0),
        Err(AnimatorError::Fps(_))
    ));
    let wild = Style {
        articulation: 5.0,
        ..Style::neutral()
    };
    assert!(matches!(
        animate_phones(&segments, None, &wild, 30.0, 0),
        Err(AnimatorError::Style {
            field: "articulation",
            ..
        })
    ));
    let huge = [PhoneSegment::new(Phone::Aa, 0.0, 1e9)];
    assert!(matches!(
        animate_phones(&huge, None, &Style::neutral(), 30.0, 0),
        Err(AnimatorError::TooLong { .. })
    ));
    let empty = animate_phones(&[], None, &Style::neutral(), 30.0, 0).unwrap();
    assert_eq!(empty.frames.len(), 1);
    assert!(empty.frames[0].iter().all(|&w| w == 0.0));
}

#[test]
fn loudness_widens_the_jaw() {
    let segments = utterance(&[("T", 0.06), ("AA1", 0.16), ("T", 0.06)]);
    let end = segments.last().unwrap().end_secs;
    let track = |l: f32| Prosody {
        fps: 100.0,
        loudness: vec![l; (end * 100.0) as usize + 2],
        pitch_hz: vec![],
    };
    let style = Style::neutral();
    let jaw = |l: f32| {
        let m = animate_phones(&segments, Some(&track(l)), &style, 30.0, 0).unwrap();
        w(&m, "jawOpen", mid(&segments[2]))
    };
    assert!(jaw(1.0) > jaw(0.5) + 0.05 && jaw(0.5) > jaw(0.0) + 0.05);
    assert!(jaw(1.0) < 0.9 && jaw(0.0) > 0.3);
}
