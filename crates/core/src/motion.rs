//! Per-frame blendshape motion and facetalk's JSON motion format:
//! `{"fps": 30, "names": [52 ARKit names], "frames": [[52 weights], …]}`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A motion that is not internally consistent.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid motion: {0}")]
pub struct MotionError(pub String);

/// Blendshape weights over time: `frames[t][i]` is the weight of `names[i]` at time `t / fps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// Frames per second.
    pub fps: f32,
    /// The channel names, one per weight in each frame.
    pub names: Vec<String>,
    /// The weights, one row per frame.
    pub frames: Vec<Vec<f32>>,
}

impl Motion {
    /// A motion after [`Motion::validate`].
    pub fn new(fps: f32, names: Vec<String>, frames: Vec<Vec<f32>>) -> Result<Self, MotionError> {
        let motion = Self { fps, names, frames };
        motion.validate()?;
        Ok(motion)
    }

    /// Checks a positive finite frame rate, unique names, and finite rows of the right width.
    pub fn validate(&self) -> Result<(), MotionError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(MotionError(format!(
                "fps must be positive, got {}",
                self.fps
            )));
        }
        let mut sorted: Vec<&str> = self.names.iter().map(String::as_str).collect();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(MotionError(format!("channel `{}` appears twice", w[0])));
        }
        for (t, frame) in self.frames.iter().enumerate() {
            if frame.len() != self.names.len() {
                return Err(MotionError(format!(
                    "frame {t} has {} weights for {} channels",
                    frame.len(),
                    self.names.len()
                )));
            }
            if frame.iter().any(|w| !w.is_finite()) {
                return Err(MotionError(format!("frame {t} has a non-finite weight")));
            }
        }
        Ok(())
    }

    /// Duration in seconds (frame count over fps).
    pub fn duration_secs(&self) -> f32 {
        self.frames.len() as f32 / self.fps
    }

    /// The frames re-ordered onto `target_names` by case-insensitive name match; channels absent from
    /// this motion are 0. Returns the frames and the names of this motion's channels left unused.
    pub fn remap(&self, target_names: &[&str]) -> (Vec<Vec<f32>>, Vec<String>) {
        let source_of: Vec<Option<usize>> = target_names
            .iter()
            .map(|t| self.names.iter().position(|n| n.eq_ignore_ascii_case(t)))
            .collect();
        let frames = self
            .frames
            .iter()
            .map(|f| source_of.iter().map(|s| s.map_or(0.0, |i| f[i])).collect())
            .collect();
        let unused = self
            .names
            .iter()
            .filter(|n| !target_names.iter().any(|t| t.eq_ignore_ascii_case(n)))
            .cloned()
            .collect();
        (frames, unused)
    }

    /// Parses and validates the JSON motion format.
    pub fn from_json(text: &str) -> Result<Self, MotionError> {
        let motion: Self =
            serde_json::from_str(text).map_err(|e| MotionError(format!("bad JSON: {e}")))?;
        motion.validate()?;
        Ok(motion)
    }

    /// The JSON motion format.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and arrays cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_and_validation() {
        let m = Motion::new(
            30.0,
            vec!["jawOpen".into(), "mouthClose".into()],
            vec![vec![0.5, 0.0]],
        )
        .unwrap();
        assert_eq!(Motion::from_json(&m.to_json()).unwrap(), m);
        assert!(Motion::from_json(r#"{"fps":0,"names":[],"frames":[]}"#).is_err());
        assert!(Motion::from_json(r#"{"fps":30,"names":["a"],"frames":[[1,2]]}"#).is_err());
        assert!(Motion::from_json(r#"{"fps":30,"names":["a","a"],"frames":[]}"#).is_err());
        assert!(Motion::from_json("{").is_err());
    }

    #[test]
    fn remap_by_name() {
        let m = Motion::new(
            30.0,
            vec!["JawOpen".into(), "extra".into()],
            vec![vec![0.5, 1.0]],
        )
        .unwrap();
        let (frames, unused) = m.remap(&["mouthClose", "jawOpen"]);
        assert_eq!(frames, vec![vec![0.0, 0.5]]);
        assert_eq!(unused, vec!["extra".to_string()]);
    }
}
