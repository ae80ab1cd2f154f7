//! The upper face: blinks, brow raises and squints on accents, and small eye saccades.
//!
//! - Blinks: the utterance is cut into cells of `60 / blink_rate` seconds and each cell gets one
//!   blink at a random place in its central 70 % (or, with probability 0.6, just after a pause of
//!   ≥ 250 ms that starts in the cell: people blink at phrase boundaries). The count over any stretch
//!   is thus the style's rate ± 1, while intervals vary from 0.3 to 1.7 times the mean. A blink
//!   lasts 120–380 ms (log-normal around 200 ms): 30 % closing, 10 % closed, 60 % opening, so it
//!   closes twice as fast as it opens. Both eyes blink together with slightly different amplitudes.
//! - Accents: with a pitch track, local pitch peaks ≥ 1.5 semitones above the utterance median and
//!   loudness peaks; without one, each primary-stressed vowel with a probability that grows with
//!   the style's brow expressiveness. An accent raises the brows (inner, and the outer ones with a
//!   left/right asymmetry) from 150 ms before its time, holds, and releases over 350 ms; strong and
//!   loud accents add a slight squint (eyes and cheeks). Overlapping accents take the maximum.
//! - Gaze: every 0.8–3 s a small saccade (40 ms) to a new fixation near the centre, sometimes
//!   back to the centre, scaled by the style's gaze amplitude.

use super::articulation::{Pose, channel};
use super::coarticulation::smoothstep;
use super::phones::PhoneSegment;
use super::prosody::Prosody;
use super::random::{Random, Stream};
use super::style::Style;

/// Shortest blink, in seconds.
pub(crate) const MIN_BLINK_SECS: f64 = 0.12;
/// Longest blink, in seconds.
pub(crate) const MAX_BLINK_SECS: f64 = 0.38;
/// Pauses at least this long, in seconds, attract blinks.
const BLINK_PAUSE_SECS: f64 = 0.25;
/// Accents closer than this, in seconds, merge into the stronger one.
const ACCENT_SPACING_SECS: f64 = 0.35;
/// Saccade duration, in seconds.
const SACCADE_SECS: f64 = 0.04;

/// One blink.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Blink {
    /// Start time in seconds.
    pub start: f64,
    /// Duration in seconds.
    pub duration: f64,
    /// Peak `eyeBlinkLeft`.
    pub left: f32,
    /// Peak `eyeBlinkRight`.
    pub right: f32,
}

impl Blink {
    /// Closure of the eyelids at `t` as a fraction of the peak: a fast raised-cosine close, a short
    /// hold, a slower open.
    fn envelope(&self, t: f64) -> f64 {
        let x = (t - self.start) / self.duration;
        if !(0.0..=1.0).contains(&x) {
            0.0
        } else if x < 0.3 {
            0.5 - 0.5 * (std::f64::consts::PI * x / 0.3).cos()
        } else if x < 0.4 {
            1.0
        } else {
            0.5 + 0.5 * (std::f64::consts::PI * (x - 0.4) / 0.6).cos()
        }
    }
}

/// A brow (and maybe squint) accent.
#[derive(Clone, Debug, PartialEq)]
struct Accent {
    /// Peak time in seconds.
    time: f64,
    /// Strength in (0, 1].
    strength: f64,
    /// Whether it squints too.
    squint: bool,
    /// Left/right balance in [−1, 1] (positive: the left side moves more).
    side: f64,
}

impl Accent {
    fn envelope(&self, t: f64) -> f64 {
        let dt = t - self.time;
        if dt < -0.15 {
            0.0
        } else if dt < 0.0 {
            smoothstep((dt + 0.15) / 0.15)
        } else if dt < 0.08 {
            1.0
        } else {
            1.0 - smoothstep((dt - 0.08) / 0.35)
        }
    }
}

/// A gaze fixation from `time` on (positive `horizontal`: towards the face's left; positive
/// `vertical`: up), in ARKit eye-look weights.
#[derive(Clone, Debug, PartialEq)]
struct Fixation {
    time: f64,
    horizontal: f64,
    vertical: f64,
}

/// The planned upper-face events of an utterance.
pub(crate) struct UpperFace {
    pub blinks: Vec<Blink>,
    accents: Vec<Accent>,
    fixations: Vec<Fixation>,
    brow: f64,
    asymmetry: f64,
}

/// The accents of an utterance: from the pitch and loudness tracks if there is a voiced pitch
/// track, else from primary-stressed vowels.
fn plan_accents(
    segments: &[PhoneSegment],
    prosody: Option<&Prosody>,
    style: &Style,
    rng: &mut Random,
) -> Vec<Accent> {
    let asymmetry = f64::from(style.asymmetry);
    let mut candidates: Vec<(f64, f64, bool)> = match prosody {
        Some(p) if p.pitch_hz.iter().filter(|&&f| f > 0.0).count() >= 5 => prosodic_accents(p),
        _ => {
            let chance = (0.25 + 0.2 * f64::from(style.brow)).min(0.8);
            let mut stressed = Vec::new();
            for s in segments
                .iter()
                .filter(|s| s.phone.is_vowel() && s.stress == Some(1))
            {
                if rng.chance(chance) {
                    let strength = rng.range(0.35, 1.0);
                    stressed.push((0.5 * (s.start_secs + s.end_secs), strength, strength > 0.75));
                }
            }
            stressed
        }
    };
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut accents: Vec<Accent> = Vec::new();
    for (time, strength, squint) in candidates {
        let side = (rng.normal() * asymmetry * 2.0).clamp(-1.0, 1.0);
        match accents.last_mut() {
            Some(last) if time - last.time < ACCENT_SPACING_SECS => {
                if strength > last.strength {
                    last.time = time;
                    last.strength = strength;
                }
                last.squint |= squint;
            }
            _ => accents.push(Accent {
                time,
                strength,
                squint,
                side,
            }),
        }
    }
    accents
}

/// Accent candidates `(time, strength, squint)` from pitch peaks and loudness peaks.
fn prosodic_accents(p: &Prosody) -> Vec<(f64, f64, bool)> {
    let fps = f64::from(p.fps);
    let mut voiced: Vec<f32> = p.pitch_hz.iter().copied().filter(|&f| f > 0.0).collect();
    voiced.sort_by(f32::total_cmp);
    let median = f64::from(voiced[voiced.len() / 2]);
    let semitones: Vec<Option<f64>> = p
        .pitch_hz
        .iter()
        .map(|&f| (f > 0.0).then(|| 12.0 * (f64::from(f) / median).log2()))
        .collect();
    let mut out = Vec::new();
    let reach = (0.2 * fps).round().max(1.0) as usize;
    for (k, st) in semitones.iter().enumerate() {
        let Some(st) = *st else { continue };
        let around = &semitones[k.saturating_sub(reach)..(k + reach + 1).min(semitones.len())];
        if st >= 1.5 && around.iter().flatten().all(|&other| other <= st) {
            out.push((k as f64 / fps, ((st - 1.0) / 4.0).clamp(0.25, 1.0), false));
        }
    }
    let loud = &p.loudness;
    let reach = (0.25 * fps).round().max(1.0) as usize;
    for (k, &l) in loud.iter().enumerate() {
        let around = &loud[k.saturating_sub(reach)..(k + reach + 1).min(loud.len())];
        let lowest = around.iter().copied().fold(1.0f32, f32::min);
        if l >= 0.85 && around.iter().all(|&o| o <= l) && l - lowest >= 0.2 {
            out.push((k as f64 / fps, f64::from(l) * 0.8, true));
        }
    }
    out
}

impl UpperFace {
    /// Plans the events of an utterance `duration` seconds long.
    pub(crate) fn plan(
        segments: &[PhoneSegment],
        prosody: Option<&Prosody>,
        style: &Style,
        duration: f64,
        seed: u64,
    ) -> Self {
        let asymmetry = f64::from(style.asymmetry);

        // Where pauses of at least BLINK_PAUSE_SECS start after some speech, in seconds.
        let mut pauses = Vec::new();
        let mut last_end: Option<f64> = None;
        for s in segments.iter().filter(|s| !s.phone.is_silence()) {
            if let Some(end) = last_end
                && s.start_secs - end >= BLINK_PAUSE_SECS
            {
                pauses.push(end);
            }
            last_end = Some(s.end_secs);
        }
        if let Some(end) = last_end
            && duration - end >= BLINK_PAUSE_SECS
        {
            pauses.push(end);
        }

        let mut rng = Random::new(seed, Stream::Blinks);
        let mut blinks: Vec<Blink> = Vec::new();
        if style.blink_rate > 0.0 {
            let cell = 60.0 / f64::from(style.blink_rate);
            let mut cell_start = 0.0;
            while cell_start < duration {
                let cell_end = cell_start + cell;
                let mut start = cell_start + cell * rng.range(0.15, 0.85);
                if let Some(&pause) = pauses.iter().find(|&&p| p >= cell_start && p < cell_end)
                    && rng.chance(0.6)
                {
                    start = pause + rng.range(0.03, 0.12);
                }
                if let Some(previous) = blinks.last() {
                    start = start.max(previous.start + previous.duration + 0.3);
                }
                let blink_duration =
                    (0.2 * (0.3 * rng.normal()).exp()).clamp(MIN_BLINK_SECS, MAX_BLINK_SECS);
                let amplitude = rng.range(0.85, 1.0);
                let difference = (0.02 + 0.3 * asymmetry) * rng.range(-1.0, 1.0);
                if start + blink_duration <= duration {
                    blinks.push(Blink {
                        start,
                        duration: blink_duration,
                        left: (amplitude * (1.0 + difference)).min(1.0) as f32,
                        right: (amplitude * (1.0 - difference)).min(1.0) as f32,
                    });
                }
                cell_start = cell_end;
            }
        }

        let mut rng = Random::new(seed, Stream::Accents);
        let accents = plan_accents(segments, prosody, style, &mut rng);

        let mut rng = Random::new(seed, Stream::Gaze);
        let mut fixations = Vec::new();
        let gaze = f64::from(style.gaze);
        if gaze > 0.0 {
            let mut time = rng.range(0.5, 2.0);
            while time < duration {
                let (horizontal, vertical) = if rng.chance(0.3) {
                    (0.0, 0.0)
                } else {
                    (
                        (0.12 * gaze * rng.normal()).clamp(-0.25, 0.25),
                        (0.06 * gaze * rng.normal()).clamp(-0.15, 0.15),
                    )
                };
                fixations.push(Fixation {
                    time,
                    horizontal,
                    vertical,
                });
                time += rng.range(0.8, 3.0);
            }
        }

        Self {
            blinks,
            accents,
            fixations,
            brow: f64::from(style.brow),
            asymmetry,
        }
    }

    /// Sets the eye, brow and cheek channels of `pose` at time `t`.
    pub(crate) fn apply(&self, t: f64, pose: &mut Pose) {
        let mut add = |name: &str, value: f64| {
            let i = channel(name);
            pose[i] = (f64::from(pose[i]) + value) as f32;
        };

        // Blinks (sorted, and they never overlap).
        let next = self.blinks.partition_point(|b| b.start + b.duration < t);
        if let Some(blink) = self.blinks.get(next).filter(|b| t >= b.start) {
            let e = blink.envelope(t);
            add("eyeBlinkLeft", e * f64::from(blink.left));
            add("eyeBlinkRight", e * f64::from(blink.right));
        }

        // Accents: the maximum over those in reach.
        let mut brow = [0.0f64; 3];
        let mut squint = [0.0f64; 2];
        let first = self.accents.partition_point(|a| a.time + 0.5 <= t);
        for accent in self.accents[first..]
            .iter()
            .take_while(|a| a.time - 0.2 < t)
        {
            let e = accent.envelope(t) * accent.strength * self.brow;
            let left = 1.0 + accent.side * self.asymmetry;
            let right = 1.0 - accent.side * self.asymmetry;
            brow[0] = brow[0].max(0.4 * e);
            brow[1] = brow[1].max(0.3 * e * left);
            brow[2] = brow[2].max(0.3 * e * right);
            if accent.squint {
                squint[0] = squint[0].max(0.15 * e * left);
                squint[1] = squint[1].max(0.15 * e * right);
            }
        }
        add("browInnerUp", brow[0]);
        add("browOuterUpLeft", brow[1]);
        add("browOuterUpRight", brow[2]);
        add("eyeSquintLeft", squint[0]);
        add("eyeSquintRight", squint[1]);
        add("cheekSquintLeft", 0.7 * squint[0]);
        add("cheekSquintRight", 0.7 * squint[1]);

        // Gaze: the current fixation, reached from the previous one by a short saccade.
        let current = self.fixations.partition_point(|f| f.time <= t);
        if current > 0 {
            let to = &self.fixations[current - 1];
            let (h0, v0) = match current.checked_sub(2) {
                Some(i) => (self.fixations[i].horizontal, self.fixations[i].vertical),
                None => (0.0, 0.0),
            };
            let s = smoothstep((t - to.time) / SACCADE_SECS);
            let h = h0 + (to.horizontal - h0) * s;
            let v = v0 + (to.vertical - v0) * s;
            // Looking towards the face's left turns the left eye out and the right eye in.
            let (left_out, right_out) = (h.max(0.0), (-h).max(0.0));
            add("eyeLookOutLeft", left_out);
            add("eyeLookInRight", left_out);
            add("eyeLookInLeft", right_out);
            add("eyeLookOutRight", right_out);
            add("eyeLookUpLeft", v.max(0.0));
            add("eyeLookUpRight", v.max(0.0));
            add("eyeLookDownLeft", (-v).max(0.0));
            add("eyeLookDownRight", (-v).max(0.0));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::animator::phones::Phone;
    use facetalk_core::arkit::ARKIT_COUNT;

    fn speech(secs: f64) -> Vec<PhoneSegment> {
        // Alternating syllables with a pause every 2 s.
        let mut out = Vec::new();
        let mut t = 0.0;
        let mut k = 0;
        while t < secs {
            let (phone, d) = match k % 12 {
                11 => (Phone::Sil, 0.4),
                i if i % 2 == 0 => (Phone::T, 0.08),
                _ => (Phone::Aa, 0.14),
            };
            let mut s = PhoneSegment::new(phone, t, (t + d).min(secs));
            if phone == Phone::Aa && k % 4 == 1 {
                s.stress = Some(1);
            }
            out.push(s);
            t += d;
            k += 1;
        }
        out
    }

    #[test]
    fn blink_plan_respects_rate_duration_and_spacing() {
        for rate in [10.0f32, 17.0, 25.0] {
            let style = Style {
                blink_rate: rate,
                ..Style::neutral()
            };
            for seed in 0..20 {
                let face = UpperFace::plan(&speech(60.0), None, &style, 60.0, seed);
                let n = face.blinks.len() as f32;
                assert!((n - rate).abs() <= 1.0, "rate {rate}, seed {seed}: {n}");
                for pair in face.blinks.windows(2) {
                    assert!(pair[1].start >= pair[0].start + pair[0].duration + 0.3 - 1e-9);
                }
                for b in &face.blinks {
                    assert!((MIN_BLINK_SECS..=MAX_BLINK_SECS).contains(&b.duration));
                    assert!(b.left > 0.8 && b.right > 0.8 && b.left != b.right);
                }
            }
        }
    }

    #[test]
    fn blinks_close_faster_than_they_open() {
        let b = Blink {
            start: 1.0,
            duration: 0.3,
            left: 1.0,
            right: 1.0,
        };
        let times: Vec<f64> = (0..=4000).map(|i| 0.95 + f64::from(i) * 1e-4).collect();
        let first = |level: f64| times.iter().find(|&&t| b.envelope(t) >= level).copied();
        let last = |level: f64| {
            times
                .iter()
                .rev()
                .find(|&&t| b.envelope(t) >= level)
                .copied()
        };
        let closing = first(0.9).unwrap() - first(0.1).unwrap();
        let opening = last(0.1).unwrap() - last(0.9).unwrap();
        assert!(opening > 1.8 * closing, "{closing} {opening}");
        assert_eq!(b.envelope(0.99), 0.0);
        assert_eq!(b.envelope(1.31), 0.0);
        assert_eq!(b.envelope(1.1), 1.0);
    }

    #[test]
    fn stressed_vowels_raise_the_brows_without_prosody() {
        let segs = speech(10.0);
        let face = UpperFace::plan(&segs, None, &Style::neutral(), 10.0, 1);
        assert!(!face.accents.is_empty());
        for a in &face.accents {
            let on_stress = segs.iter().any(|s| {
                s.stress == Some(1) && (0.5 * (s.start_secs + s.end_secs) - a.time).abs() < 1e-9
            });
            assert!(on_stress);
        }
        let mut pose = [0.0; ARKIT_COUNT];
        face.apply(face.accents[0].time, &mut pose);
        assert!(pose[channel("browInnerUp")] > 0.1);
        let none = UpperFace::plan(
            &segs,
            None,
            &Style {
                brow: 0.0,
                ..Style::neutral()
            },
            10.0,
            1,
        );
        let mut pose = [0.0; ARKIT_COUNT];
        none.apply(face.accents[0].time, &mut pose);
        assert_eq!(pose[channel("browInnerUp")], 0.0);
    }

    #[test]
    fn pitch_peaks_are_accents() {
        let fps = 100.0;
        // 150 Hz with a 4-semitone rise around 1.0 s and a loud burst around 2.0 s.
        let pitch: Vec<f32> = (0..300)
            .map(|k| {
                let t = k as f32 / fps;
                150.0 * 2f32.powf(4.0 / 12.0 * (-((t - 1.0) / 0.1).powi(2)).exp())
            })
            .collect();
        let loudness: Vec<f32> = (0..300)
            .map(|k| {
                let t = k as f32 / fps;
                0.5 + 0.45 * (-((t - 2.0) / 0.1).powi(2)).exp()
            })
            .collect();
        let prosody = Prosody {
            fps,
            loudness,
            pitch_hz: pitch,
        };
        let face = UpperFace::plan(&[], Some(&prosody), &Style::neutral(), 3.0, 0);
        let times: Vec<(f64, bool)> = face.accents.iter().map(|a| (a.time, a.squint)).collect();
        assert_eq!(times.len(), 2, "{times:?}");
        assert!((times[0].0 - 1.0).abs() < 0.02 && !times[0].1);
        assert!((times[1].0 - 2.0).abs() < 0.02 && times[1].1);
    }

    #[test]
    fn gaze_stays_small_and_off_when_disabled() {
        let face = UpperFace::plan(&[], None, &Style::neutral(), 20.0, 4);
        assert!(face.fixations.len() > 4);
        let looks: Vec<usize> = ["In", "Out", "Up", "Down"]
            .iter()
            .flat_map(|d| ["Left", "Right"].map(|side| channel(&format!("eyeLook{d}{side}"))))
            .collect();
        let mut moved = 0.0f32;
        for k in 0..2000 {
            let mut pose = [0.0; ARKIT_COUNT];
            face.apply(f64::from(k) * 0.01, &mut pose);
            for &i in &looks {
                assert!((0.0..=0.25).contains(&pose[i]));
                moved = moved.max(pose[i]);
            }
        }
        assert!(moved > 0.02);
        let still = UpperFace::plan(
            &[],
            None,
            &Style {
                gaze: 0.0,
                ..Style::neutral()
            },
            20.0,
            4,
        );
        assert!(still.fixations.is_empty());
    }
}
