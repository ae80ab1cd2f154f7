//! Per-speaker animation style: how wide, how crisp, how jaw- or lip-driven, how lively the upper face.

use serde::{Deserialize, Serialize};

use super::random::{Random, Stream};

/// Per-speaker style parameters. Missing fields in JSON take the [`Style::neutral`] value; unknown
/// fields are rejected. [`Style::validate`] gives each field's accepted range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Style {
    /// Overall amplitude of the mouth articulation, 1 = reference (0.3–1.8).
    pub articulation: f32,
    /// Balance of the jaw against the lips, −1 (lips do the work, little jaw) … +1 (jaw-driven,
    /// lazy lips); 0 is balanced. Lip *contacts* (closures, lip-teeth) are never weakened.
    pub jaw_balance: f32,
    /// Coarticulation spread: scales the time widths of the dominance functions, 0.6 (crisp, each
    /// phone reaches its target) … 1.6 (slurred, neighbours blend).
    pub coarticulation: f32,
    /// Smile bias added to the mouth corners (0–0.5).
    pub smile: f32,
    /// Mean blinks per minute (0–60; people blink 10–25 times a minute while talking).
    pub blink_rate: f32,
    /// Left/right asymmetry of mouth, brows and blinks (0–0.4).
    pub asymmetry: f32,
    /// Brow expressiveness: amplitude of brow raises and squints on accents (0–2).
    pub brow: f32,
    /// How strongly per-frame loudness scales the articulation, when prosody is given (0–1).
    pub loudness: f32,
    /// Amplitude of small eye saccades, 0 = steady gaze (0–1).
    pub gaze: f32,
}

/// The named presets, in [`Style::preset`]'s order.
pub const STYLE_PRESETS: [&str; 7] = [
    "neutral",
    "expressive",
    "subtle",
    "precise",
    "lazy",
    "cheerful",
    "stern",
];

impl Default for Style {
    fn default() -> Self {
        Self::neutral()
    }
}

impl Style {
    /// The reference style: moderate articulation and expressiveness.
    pub fn neutral() -> Self {
        Self {
            articulation: 1.0,
            jaw_balance: 0.0,
            coarticulation: 1.0,
            smile: 0.05,
            blink_rate: 17.0,
            asymmetry: 0.08,
            brow: 1.0,
            loudness: 0.5,
            gaze: 0.4,
        }
    }

    /// A named preset (see [`STYLE_PRESETS`]), case-insensitive.
    pub fn preset(name: &str) -> Option<Self> {
        let neutral = Self::neutral();
        let style = match name.to_ascii_lowercase().as_str() {
            "neutral" => neutral,
            "expressive" => Self {
                articulation: 1.25,
                jaw_balance: 0.15,
                coarticulation: 0.9,
                smile: 0.1,
                blink_rate: 20.0,
                asymmetry: 0.15,
                brow: 1.6,
                loudness: 0.8,
                gaze: 0.6,
            },
            "subtle" => Self {
                articulation: 0.7,
                jaw_balance: -0.1,
                coarticulation: 1.15,
                smile: 0.03,
                blink_rate: 13.0,
                asymmetry: 0.05,
                brow: 0.4,
                loudness: 0.3,
                gaze: 0.2,
            },
            "precise" => Self {
                articulation: 1.1,
                jaw_balance: -0.3,
                coarticulation: 0.7,
                smile: 0.04,
                blink_rate: 15.0,
                asymmetry: 0.04,
                brow: 0.8,
                loudness: 0.5,
                gaze: 0.3,
            },
            "lazy" => Self {
                articulation: 0.75,
                jaw_balance: 0.5,
                coarticulation: 1.45,
                smile: 0.02,
                blink_rate: 22.0,
                asymmetry: 0.2,
                brow: 0.5,
                loudness: 0.4,
                gaze: 0.3,
            },
            "cheerful" => Self {
                articulation: 1.1,
                jaw_balance: 0.1,
                coarticulation: 1.0,
                smile: 0.3,
                blink_rate: 19.0,
                asymmetry: 0.1,
                brow: 1.3,
                loudness: 0.6,
                gaze: 0.5,
            },
            "stern" => Self {
                articulation: 0.9,
                jaw_balance: -0.2,
                coarticulation: 0.85,
                smile: 0.0,
                blink_rate: 11.0,
                asymmetry: 0.06,
                brow: 0.6,
                loudness: 0.5,
                gaze: 0.15,
            },
            _ => return None,
        };
        Some(style)
    }

    /// A style for corpus variety: a preset picked by the seed, each parameter perturbed within
    /// plausible bounds (blink rate stays within 10–25 per minute). Deterministic for a seed.
    pub fn from_seed(seed: u64) -> Self {
        let mut rng = Random::new(seed, Stream::Style);
        let index =
            ((rng.uniform() * STYLE_PRESETS.len() as f64) as usize).min(STYLE_PRESETS.len() - 1);
        let base = Self::preset(STYLE_PRESETS[index]).unwrap_or_default();
        let mut vary = |value: f32, spread: f64, lo: f32, hi: f32| {
            (value + (rng.normal() * spread) as f32).clamp(lo, hi)
        };
        Self {
            articulation: vary(base.articulation, 0.12, 0.6, 1.4),
            jaw_balance: vary(base.jaw_balance, 0.15, -0.6, 0.6),
            coarticulation: vary(base.coarticulation, 0.1, 0.65, 1.5),
            smile: vary(base.smile, 0.05, 0.0, 0.35),
            blink_rate: vary(base.blink_rate, 2.5, 10.0, 25.0),
            asymmetry: vary(base.asymmetry, 0.04, 0.0, 0.3),
            brow: vary(base.brow, 0.25, 0.2, 1.8),
            loudness: vary(base.loudness, 0.1, 0.1, 0.9),
            gaze: vary(base.gaze, 0.1, 0.0, 0.8),
        }
    }

    /// Checks that every field is finite and within its documented range; on failure names the
    /// field and its value.
    pub fn validate(&self) -> Result<(), (&'static str, f32)> {
        let fields = [
            ("articulation", self.articulation, 0.3, 1.8),
            ("jaw_balance", self.jaw_balance, -1.0, 1.0),
            ("coarticulation", self.coarticulation, 0.6, 1.6),
            ("smile", self.smile, 0.0, 0.5),
            ("blink_rate", self.blink_rate, 0.0, 60.0),
            ("asymmetry", self.asymmetry, 0.0, 0.4),
            ("brow", self.brow, 0.0, 2.0),
            ("loudness", self.loudness, 0.0, 1.0),
            ("gaze", self.gaze, 0.0, 1.0),
        ];
        match fields
            .iter()
            .find(|(_, value, lo, hi)| !(*lo..=*hi).contains(value))
        {
            Some(&(name, value, _, _)) => Err((name, value)),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_distinct_and_talkers_blink_normally() {
        let styles: Vec<Style> = STYLE_PRESETS
            .iter()
            .map(|name| Style::preset(name).unwrap())
            .collect();
        for (name, style) in STYLE_PRESETS.iter().zip(&styles) {
            assert_eq!(style.validate(), Ok(()), "{name}");
            assert!((10.0..=25.0).contains(&style.blink_rate), "{name}");
        }
        for (i, a) in styles.iter().enumerate() {
            assert!(styles[i + 1..].iter().all(|b| a != b));
        }
        assert_eq!(Style::preset("LAZY"), Style::preset("lazy"));
        assert_eq!(Style::preset("grumpy"), None);
    }

    #[test]
    fn seeded_styles_are_deterministic_valid_and_varied() {
        assert_eq!(Style::from_seed(3), Style::from_seed(3));
        let styles: Vec<Style> = (0..200).map(Style::from_seed).collect();
        for style in &styles {
            assert_eq!(style.validate(), Ok(()));
            assert!((10.0..=25.0).contains(&style.blink_rate));
        }
        let smiles: Vec<f32> = styles.iter().map(|s| s.smile).collect();
        let spread = smiles.iter().cloned().fold(f32::MIN, f32::max)
            - smiles.iter().cloned().fold(f32::MAX, f32::min);
        assert!(spread > 0.2, "{spread}");
    }

    #[test]
    fn serde_round_trip_defaults_and_rejections() {
        let style = Style::preset("expressive").unwrap();
        let json = serde_json::to_string(&style).unwrap();
        assert_eq!(serde_json::from_str::<Style>(&json).unwrap(), style);
        let partial: Style = serde_json::from_str(r#"{"smile": 0.2}"#).unwrap();
        assert_eq!(
            partial,
            Style {
                smile: 0.2,
                ..Style::neutral()
            }
        );
        assert!(serde_json::from_str::<Style>(r#"{"smiel": 0.2}"#).is_err());
        let bad = Style {
            brow: f32::NAN,
            ..Style::neutral()
        };
        assert_eq!(bad.validate().unwrap_err().0, "brow");
        let bad = Style {
            blink_rate: 100.0,
            ..Style::neutral()
        };
        assert_eq!(bad.validate(), Err(("blink_rate", 100.0)));
    }
}
