//! Cohen–Massaro coarticulation: each phone is a gesture with a target and, per channel group, a
//! dominance function over time; the mouth at time `t` is, channel by channel,
//! `Σᵢ Dᵢ(t)·targetᵢ(t) / Σᵢ Dᵢ(t)` over the gestures of the utterance.
//!
//! Extensions of the original model, all in service of crisp contacts and a quiet mouth in pauses:
//!
//! - each gesture's dominance peaks over a *core* — its segment less a margin at each end (at least
//!   its midpoint) — and falls off outside it as `α·exp(−(τ/width)^c)` with `τ` the distance to the
//!   core, so that long phones hold their target (in the original model the core is a point);
//! - contacts (bilabials, labiodentals) keep their core at least half a frame either side of the
//!   segment midpoint, so the frame nearest the midpoint is always inside it. There a bilabial's lip
//!   and jaw dominance, [`BILABIAL_ALPHA`](super::articulation::BILABIAL_ALPHA) = 40, is over 40 times any other phone's peak dominance
//!   that is not another contact (vowels have α ≤ 1.2, a long pause 1.5), so the lips close to
//!   within a few percent of the closed target whatever the neighbours;
//! - gaps between segments become silence; consecutive silences merge. A silence's dominance and
//!   closing grow smoothly with its length (`longness` 0 below 100 ms, 1 from 200 ms; silence at the
//!   start or end counts as long), so a long pause relaxes to the neutral, closed mouth while a short
//!   pause between words only pulls the neighbours partly closed;
//! - a diphthong's target moves from its first to its second pose between 20 % and 85 % of the
//!   segment;
//! - the style's coarticulation factor scales every width except the jaw and lip widths of
//!   contacts.

use facetalk_core::arkit::ARKIT_COUNT;

use super::articulation::{Articulation, GROUPS, Group, Pose, articulation, channel_groups};
use super::phones::{Phone, PhoneSegment};

/// Gestures whose core is further than this from `t`, in seconds, are left out of the blend; the
/// widest dominance (anticipatory rounding, 0.16 s × 1.6) has decayed below 10⁻⁶ of its peak there.
const WINDOW_SECS: f64 = 1.5;

/// Gaps between segments longer than this, in seconds, are silence.
const GAP_SECS: f64 = 0.001;

/// Smoothstep of `x` clamped to [0, 1].
pub(crate) fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// One phone's gesture.
struct Gesture {
    start: f64,
    end: f64,
    /// Where the dominance is at its peak.
    core: (f64, f64),
    articulation: Articulation,
    silence: bool,
}

impl Gesture {
    /// The target at time `t` (moving within the segment for diphthongs).
    fn target(&self, t: f64) -> Pose {
        let Some(second) = &self.articulation.second else {
            return self.articulation.first;
        };
        let duration = self.end - self.start;
        let progress = if duration > 0.0 {
            smoothstep((t - self.start - 0.2 * duration) / (0.65 * duration))
        } else if t < self.start {
            0.0
        } else {
            1.0
        };
        let mut pose = self.articulation.first;
        for (w, &b) in pose.iter_mut().zip(second) {
            *w += (b - *w) * progress as f32;
        }
        pose
    }

    /// The dominance of each group at time `t`.
    fn dominance(&self, t: f64) -> [f64; GROUPS] {
        let (tau, before) = if t < self.core.0 {
            (self.core.0 - t, true)
        } else {
            ((t - self.core.1).max(0.0), false)
        };
        self.articulation.dominance.map(|d| {
            let width = if before { d.before } else { d.after };
            d.alpha * (-(tau / width).powf(d.power)).exp()
        })
    }
}

/// The blended mouth of an utterance.
pub(crate) struct Coarticulator {
    gestures: Vec<Gesture>,
    groups: [Option<Group>; ARKIT_COUNT],
}

impl Coarticulator {
    /// Gestures for time-ordered, non-overlapping `segments` (see
    /// [`super::phones::normalize_segments`]). `spread` scales dominance widths (the style's
    /// coarticulation); `fps` sets the minimum contact core.
    pub(crate) fn new(segments: &[PhoneSegment], spread: f64, fps: f64) -> Self {
        // The timeline: segments with gaps filled by silence and runs of silence merged.
        let mut timeline: Vec<(Phone, f64, f64)> = Vec::with_capacity(segments.len() + 1);
        let mut cursor = 0.0;
        for segment in segments {
            if segment.start_secs - cursor > GAP_SECS {
                timeline.push((Phone::Sil, cursor, segment.start_secs));
            }
            timeline.push((segment.phone, segment.start_secs, segment.end_secs));
            cursor = segment.end_secs;
        }
        let mut merged: Vec<(Phone, f64, f64)> = Vec::with_capacity(timeline.len());
        for (phone, start, end) in timeline {
            match merged.last_mut() {
                Some(last) if last.0.is_silence() && phone.is_silence() => last.2 = end,
                _ if phone.is_silence() && end <= start => {}
                _ => merged.push((phone, start, end)),
            }
        }

        let count = merged.len();
        let min_contact_half = 0.5 / fps + 0.002;
        let gestures = merged
            .iter()
            .enumerate()
            .map(|(index, &(phone, start, end))| {
                let duration = end - start;
                let edge = index == 0 || index + 1 == count;
                let longness = if edge {
                    1.0
                } else {
                    smoothstep((duration - 0.1) / 0.1)
                };
                let mut articulation = articulation(phone, longness);
                for (group, d) in articulation.dominance.iter_mut().enumerate() {
                    let contact = articulation.contact
                        && (group == Group::Jaw as usize || group == Group::Lips as usize);
                    if !contact {
                        d.before *= spread;
                        d.after *= spread;
                    }
                }
                let margin = if articulation.contact {
                    articulation.margin
                } else {
                    articulation.margin.min(duration / 4.0)
                };
                let mid = 0.5 * (start + end);
                let mut core = if duration > 2.0 * margin {
                    (start + margin, end - margin)
                } else {
                    (mid, mid)
                };
                if phone.is_silence() && index == 0 {
                    core.0 = start;
                }
                if phone.is_silence() && index + 1 == count {
                    core.1 = end;
                }
                if articulation.contact {
                    core.0 = core.0.min(mid - min_contact_half);
                    core.1 = core.1.max(mid + min_contact_half);
                }
                Gesture {
                    start,
                    end,
                    core,
                    articulation,
                    silence: phone.is_silence(),
                }
            })
            .collect();
        Self {
            gestures,
            groups: channel_groups(),
        }
    }

    /// The blended mouth pose at time `t` (seconds), channels outside the mouth groups 0, and how
    /// much the speaker is speaking rather than pausing (the share of the jaw dominance held by
    /// phones other than silence, in [0, 1]).
    ///
    /// `gains` multiplies, channel by channel, the targets of every gesture except contacts (style
    /// and loudness amplitude), so that a louder or wider style never opens a closure.
    pub(crate) fn evaluate(&self, t: f64, gains: &Pose) -> (Pose, f32) {
        let mut speech = 0.0f64;
        let mut numerator = [0.0f64; ARKIT_COUNT];
        let mut denominator = [0.0f64; GROUPS];
        let first = self
            .gestures
            .partition_point(|g| g.end.max(g.core.1) < t - WINDOW_SECS);
        for gesture in &self.gestures[first..] {
            if gesture.start.min(gesture.core.0) > t + WINDOW_SECS {
                break;
            }
            let dominance = gesture.dominance(t);
            let mut target = gesture.target(t);
            if !gesture.articulation.contact {
                for (w, g) in target.iter_mut().zip(gains) {
                    *w *= g;
                }
            }
            for (group, d) in denominator.iter_mut().zip(dominance) {
                *group += d;
            }
            if !gesture.silence {
                speech += dominance[Group::Jaw as usize];
            }
            for ((n, &w), group) in numerator.iter_mut().zip(&target).zip(&self.groups) {
                if let Some(group) = group {
                    *n += dominance[*group as usize] * f64::from(w);
                }
            }
        }
        let mut pose = [0.0f32; ARKIT_COUNT];
        for ((p, n), group) in pose.iter_mut().zip(numerator).zip(&self.groups) {
            if let Some(group) = group {
                let d = denominator[*group as usize];
                if d > 1e-12 {
                    *p = (n / d) as f32;
                }
            }
        }
        let jaw = denominator[Group::Jaw as usize];
        let speaking = if jaw > 1e-12 { speech / jaw } else { 0.0 };
        (pose, speaking as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::super::articulation::channel;
    use super::*;

    fn segments(phones: &[(Phone, f64)]) -> Vec<PhoneSegment> {
        let mut t = 0.0;
        phones
            .iter()
            .map(|&(phone, duration)| {
                let segment = PhoneSegment::new(phone, t, t + duration);
                t += duration;
                segment
            })
            .collect()
    }

    #[test]
    fn gaps_become_silence_and_silences_merge() {
        let segs = [
            PhoneSegment::new(Phone::Aa, 0.3, 0.5),
            PhoneSegment::new(Phone::Sil, 0.5, 0.6),
            PhoneSegment::new(Phone::Sil, 0.6, 0.7),
            PhoneSegment::new(Phone::Aa, 0.9, 1.0),
        ];
        let c = Coarticulator::new(&segs, 1.0, 30.0);
        let spans: Vec<_> = c.gestures.iter().map(|g| (g.start, g.end)).collect();
        assert_eq!(spans, [(0.0, 0.3), (0.3, 0.5), (0.5, 0.9), (0.9, 1.0)]);
    }

    #[test]
    fn a_long_vowel_holds_its_target() {
        let c = Coarticulator::new(
            &segments(&[(Phone::Sil, 0.3), (Phone::Aa, 0.4), (Phone::Sil, 0.3)]),
            1.0,
            30.0,
        );
        let jaw = channel("jawOpen");
        assert!((c.evaluate(0.5, &[1.0; ARKIT_COUNT]).0[jaw] - 0.62).abs() < 0.01);
        assert!(c.evaluate(0.05, &[1.0; ARKIT_COUNT]).0[jaw] < 0.01);
    }

    #[test]
    fn diphthongs_move_between_targets() {
        let c = Coarticulator::new(
            &segments(&[(Phone::Sil, 0.3), (Phone::Ay, 0.3), (Phone::Sil, 0.3)]),
            1.0,
            30.0,
        );
        let (jaw, stretch) = (channel("jawOpen"), channel("mouthStretchLeft"));
        let early = c.evaluate(0.36, &[1.0; ARKIT_COUNT]).0;
        let late = c.evaluate(0.55, &[1.0; ARKIT_COUNT]).0;
        assert!(early[jaw] > late[jaw] + 0.2, "{} {}", early[jaw], late[jaw]);
        assert!(late[stretch] > early[stretch] + 0.15);
    }

    #[test]
    fn short_pauses_do_not_close_the_mouth() {
        let jaw_in_pause = |pause: f64| {
            let c = Coarticulator::new(
                &segments(&[
                    (Phone::Sil, 0.3),
                    (Phone::Aa, 0.15),
                    (Phone::Sil, pause),
                    (Phone::Aa, 0.15),
                    (Phone::Sil, 0.3),
                ]),
                1.0,
                30.0,
            );
            c.evaluate(0.45 + pause / 2.0, &[1.0; ARKIT_COUNT]).0[channel("jawOpen")]
        };
        assert!(jaw_in_pause(0.06) > 0.2, "{}", jaw_in_pause(0.06));
        assert!(jaw_in_pause(0.6) < 0.01);
    }
}
