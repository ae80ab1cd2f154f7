//! Motion intensity: how far the face moves from neutral. Blendshape weights are scaled and
//! clamped, `w' = clamp(w · x, 0, 1)`; vertex motion is scaled about the neutral face,
//! `p' = n + x · (p − n)`. At 1, weights are only clamped to [0, 1].

use std::str::FromStr;

use facetalk_core::Motion;
use thiserror::Error;

/// The largest accepted intensity.
pub const MAX_INTENSITY: f32 = 3.0;

/// An intensity outside (0, [`MAX_INTENSITY`]], or text that is not a number.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum IntensityError {
    /// Not in (0, [`MAX_INTENSITY`]] (or not finite).
    #[error("intensity must be greater than 0 and at most {MAX_INTENSITY}, got {0}")]
    OutOfRange(f32),
    /// Not a number.
    #[error("intensity `{0}` is not a number")]
    NotANumber(String),
}

/// A validated intensity in (0, [`MAX_INTENSITY`]].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intensity(f32);

impl Intensity {
    /// `x` if it is in (0, [`MAX_INTENSITY`]].
    pub fn new(x: f32) -> Result<Self, IntensityError> {
        if x.is_finite() && x > 0.0 && x <= MAX_INTENSITY {
            Ok(Self(x))
        } else {
            Err(IntensityError::OutOfRange(x))
        }
    }

    /// The factor.
    pub fn value(self) -> f32 {
        self.0
    }

    /// Scales every blendshape weight: `w' = clamp(w · x, 0, 1)`.
    pub fn scale_weights(self, motion: &mut Motion) {
        for w in motion.frames.iter_mut().flatten() {
            *w = (*w * self.0).clamp(0.0, 1.0);
        }
    }

    /// Scales vertex motion about the neutral face: `p' = n + x · (p − n)` per vertex, where
    /// `neutral` is the `[V, 3]` neutral positions (flattened) repeated every frame. With `None`,
    /// `positions` are offsets from neutral and are scaled as they are (`o' = x · o`).
    pub fn scale_vertices(self, positions: &mut [[f32; 3]], neutral: Option<&[f32]>) {
        let x = self.0;
        match neutral {
            None => positions.iter_mut().flatten().for_each(|c| *c *= x),
            Some(neutral) => {
                let vertices = neutral.len() / 3;
                if vertices == 0 {
                    return;
                }
                for frame in positions.chunks_mut(vertices) {
                    for (p, n) in frame.iter_mut().zip(neutral.chunks_exact(3)) {
                        for (c, &n) in p.iter_mut().zip(n) {
                            *c = n + x * (*c - n);
                        }
                    }
                }
            }
        }
    }
}

impl FromStr for Intensity {
    type Err = IntensityError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let x: f32 = text
            .trim()
            .parse()
            .map_err(|_| IntensityError::NotANumber(text.to_string()))?;
        Self::new(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_only_zero_to_three() {
        for x in [0.0, -1.0, 3.01, f32::NAN, f32::INFINITY] {
            assert!(Intensity::new(x).is_err(), "{x}");
        }
        assert_eq!(Intensity::new(3.0).unwrap().value(), 3.0);
        assert_eq!("0.5".parse::<Intensity>().unwrap().value(), 0.5);
        assert!(matches!(
            "loud".parse::<Intensity>(),
            Err(IntensityError::NotANumber(_))
        ));
    }

    #[test]
    fn weights_scale_and_clamp() {
        let mut motion = Motion {
            fps: 30.0,
            names: vec!["jawOpen".into(), "mouthClose".into()],
            frames: vec![vec![0.2, 0.6], vec![0.0, 0.4]],
        };
        Intensity::new(2.0).unwrap().scale_weights(&mut motion);
        assert_eq!(motion.frames, vec![vec![0.4, 1.0], vec![0.0, 0.8]]);
        Intensity::new(0.5).unwrap().scale_weights(&mut motion);
        assert_eq!(motion.frames, vec![vec![0.2, 0.5], vec![0.0, 0.4]]);
    }

    #[test]
    fn vertices_scale_about_neutral() {
        let neutral = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
        // Two frames of two vertices.
        let mut positions = vec![[2.0, 1.0, 0.0], [0.5, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0; 3]];
        Intensity::new(2.0)
            .unwrap()
            .scale_vertices(&mut positions, Some(&neutral));
        assert_eq!(
            positions,
            vec![[3.0, 1.0, -1.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0; 3]]
        );
        let mut offsets = vec![[0.1, -0.2, 0.0]];
        Intensity::new(3.0)
            .unwrap()
            .scale_vertices(&mut offsets, None);
        assert!((offsets[0][0] - 0.3).abs() < 1e-6 && (offsets[0][1] + 0.6).abs() < 1e-6);
    }
}
