//! The phone-driven animator on the real default head: at every bilabial the lips touch in the
//! mesh, open vowels part them, and the lips never pass through each other.

use facetalk::animator::STYLE_PRESETS;
use facetalk::assets::{HeadRegions, default_head, default_head_regions};
use facetalk::{Phone, PhoneSegment, Style, animate_phones, parse_phone_tsv};
use facetalk_core::{MorphRig, Motion};

const SAMPLE: &str = include_str!("../../../assets/samples/hello.tsv");

/// Vertical opening between the midline vertices of the two lip edges, in metres; negative when
/// the upper lip is below the lower one.
fn lip_opening(rig: &MorphRig, regions: &HeadRegions, weights: &[f32]) -> f32 {
    let p = rig.pose(weights).unwrap();
    let midline = |set: &[u32]| {
        set.iter()
            .map(|&i| p[i as usize])
            .min_by(|a, b| a[0].abs().total_cmp(&b[0].abs()))
            .unwrap()
    };
    midline(&regions.lip_upper)[1] - midline(&regions.lip_lower)[1]
}

fn frame(motion: &Motion, t: f64) -> &[f32] {
    let k = ((t * f64::from(motion.fps)).round() as usize).min(motion.frames.len() - 1);
    &motion.frames[k]
}

fn sentences() -> Vec<Vec<PhoneSegment>> {
    let build = |phones: &[(&str, f64)]| {
        let mut t = 0.0;
        phones
            .iter()
            .map(|(label, dur)| {
                let segment = PhoneSegment::new(label.parse::<Phone>().unwrap(), t, t + dur);
                t += dur;
                segment
            })
            .collect::<Vec<_>>()
    };
    vec![
        parse_phone_tsv(SAMPLE).unwrap(),
        build(&[
            ("sil", 0.3),
            ("AA", 0.2),
            ("B", 0.06),
            ("AA", 0.2),
            ("P", 0.07),
            ("AE", 0.18),
            ("M", 0.08),
            ("AA", 0.25),
            ("sil", 0.4),
        ]),
    ]
}

#[test]
fn lips_touch_at_every_bilabial_and_part_on_open_vowels() {
    let rig = default_head().unwrap();
    let regions = default_head_regions().unwrap();
    for (n, segments) in sentences().iter().enumerate() {
        for name in STYLE_PRESETS {
            let style = Style::preset(name).unwrap();
            let motion = animate_phones(segments, None, &style, 30.0, 7).unwrap();
            for s in segments {
                let mid = 0.5 * (s.start_secs + s.end_secs);
                let open = lip_opening(&rig, &regions, frame(&motion, mid));
                match s.phone {
                    // Touching: no more than 1 mm open (pressed lips overlap slightly; the
                    // pass-through bound below limits that).
                    Phone::P | Phone::B | Phone::M => assert!(
                        open <= 0.001,
                        "sentence {n} / {name}: {:?} at {mid:.3}s: lips {:.2} mm apart",
                        s.phone,
                        open * 1e3
                    ),
                    Phone::Aa | Phone::Ae if s.duration_secs() >= 0.15 => assert!(
                        open >= 0.008,
                        "sentence {n} / {name}: {:?} at {mid:.3}s: opening {:.2} mm",
                        s.phone,
                        open * 1e3
                    ),
                    _ => {}
                }
            }
            for (k, weights) in motion.frames.iter().enumerate() {
                let open = lip_opening(&rig, &regions, weights);
                assert!(
                    open >= -0.003,
                    "sentence {n} / {name}: frame {k}: upper lip {:.2} mm below the lower",
                    -open * 1e3
                );
            }
        }
    }
}
