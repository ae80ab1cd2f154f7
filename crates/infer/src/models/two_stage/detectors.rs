//! `facetalk_train.detectors`: two logistic units on one frame of the audio features (after
//! `audio_feature_map`) — row 0 the probability that the lips are sealed, row 1 that the frame is
//! in an open vowel — whose ramps floor the output's seal fraction and jawOpen
//! ([`DetectorsConfig`]). They read nothing but the frame's own features, so they add no
//! look-ahead; the decoder's feedback is the unfloored motion.

use facetalk_core::Weights;
use facetalk_core::ops::InvariantLinear;

use super::config::DetectorsConfig;
use super::layers::load_linear;
use crate::models::ModelError;

/// The probabilities of one frame: `[P(sealed), P(open vowel)]`.
pub type Detection = [f32; 2];

/// The loaded units (`detectors.weight [2, d]`, `detectors.bias [2]`).
#[derive(Debug)]
pub struct FrameDetectors {
    unit: InvariantLinear,
}

impl FrameDetectors {
    /// Loads `detectors.*` for audio features of width `d`.
    pub fn load(w: &Weights, d: usize) -> Result<Self, ModelError> {
        Ok(Self {
            unit: load_linear(&w.prefix("detectors"), d, 2, true)?,
        })
    }

    /// The probabilities of each row of `audio` (`[n, d]` audio features, row-major).
    pub fn forward(&self, audio: &[f32]) -> Result<Vec<Detection>, ModelError> {
        let logits = self.unit.forward(audio)?;
        Ok(logits
            .chunks_exact(2)
            .map(|l| [sigmoid(l[0]), sigmoid(l[1])])
            .collect())
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl DetectorsConfig {
    /// Floors one output frame in data units, with the seal fraction still in column `close`:
    /// `row[close] = max(row[close], seal(p₀))`, `row[jaw] = max(row[jaw], open(p₁))`.
    pub fn floor(&self, row: &mut [f32], p: Detection, close: usize, jaw: usize) {
        if let Some(seal) = &self.seal {
            row[close] = row[close].max(seal.at(p[0]));
        }
        if let Some(open) = &self.open {
            row[jaw] = row[jaw].max(open.at(p[1]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::config::Ramp;
    use super::*;

    #[test]
    fn floors_raise_the_seal_and_the_jaw_only_where_the_ramps_do() {
        let cfg = DetectorsConfig {
            seal: Some(Ramp {
                start: 0.2,
                end: 0.4,
                jaw_open: 1.0,
            }),
            open: Some(Ramp {
                start: 0.5,
                end: 0.7,
                jaw_open: 0.3,
            }),
        };
        let mut row = vec![0.1, 0.05, 9.0];
        cfg.floor(&mut row, [0.3, 0.6], 0, 1);
        assert!((row[0] - 0.5).abs() < 1e-6, "seal ramp halfway: {row:?}");
        assert!((row[1] - 0.15).abs() < 1e-6, "open ramp halfway: {row:?}");
        assert_eq!(row[2], 9.0);
        let mut high = vec![0.9, 0.8, 0.0];
        cfg.floor(&mut high, [0.1, 0.1], 0, 1);
        assert_eq!(high, vec![0.9, 0.8, 0.0], "a floor never lowers a value");
        let off = DetectorsConfig::default();
        let mut same = vec![0.0, 0.0, 0.0];
        off.floor(&mut same, [1.0, 1.0], 0, 1);
        assert_eq!(same, vec![0.0, 0.0, 0.0], "no ramps: no floors");
    }
}
