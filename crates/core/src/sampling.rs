//! A motion laid onto a rig: its channels matched to the rig's targets by name, and the weights
//! at any time, interpolated linearly between frames.

use crate::{MorphRig, Motion};

/// Per-frame weights in the rig's target order.
#[derive(Clone, Debug, PartialEq)]
pub struct RigMotion {
    /// Frames per second.
    pub fps: f32,
    /// One row per frame, one weight per rig target.
    pub frames: Vec<Vec<f32>>,
    /// The motion's channels that no target of the rig has.
    pub unused_channels: Vec<String>,
}

impl RigMotion {
    /// `motion` matched onto `rig`'s targets (case-insensitive names; targets with no channel
    /// stay at 0).
    pub fn new(motion: &Motion, rig: &MorphRig) -> Self {
        Self::for_targets(motion, &rig.target_names())
    }

    /// `motion` matched onto morph targets of these names, in this order (an engine's mesh;
    /// case-insensitive; targets with no channel stay at 0).
    ///
    /// ```
    /// use facetalk_core::{Motion, RigMotion};
    ///
    /// let names = vec!["jawOpen".to_string(), "mouthClose".to_string()];
    /// let motion = Motion::new(30.0, names, vec![vec![0.0, 0.0], vec![0.6, 0.3]])?;
    /// // An avatar whose targets are named differently in case, with one non-ARKit target.
    /// let on_avatar = RigMotion::for_targets(&motion, &["JawOpen", "Frown_custom"]);
    /// let mut weights = Vec::new();
    /// on_avatar.weights_at(0.5 / 30.0, &mut weights); // halfway between the two frames
    /// assert_eq!(weights, [0.3, 0.0]);
    /// assert_eq!(on_avatar.unused_channels, ["mouthClose"]);
    /// # Ok::<(), facetalk_core::MotionError>(())
    /// ```
    pub fn for_targets(motion: &Motion, target_names: &[&str]) -> Self {
        let (frames, unused_channels) = motion.remap(target_names);
        Self {
            fps: motion.fps,
            frames,
            unused_channels,
        }
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// The frame shown at `time_secs` (the last one at or before it), clamped to the motion.
    pub fn frame_at(&self, time_secs: f64) -> usize {
        let last = self.frames.len().saturating_sub(1);
        ((time_secs.max(0.0) * f64::from(self.fps) + 1e-6).floor() as usize).min(last)
    }

    /// The weights at `time_secs`, between the two nearest frames; the first frame before the
    /// start, the last after the end, nothing for an empty motion.
    pub fn weights_at(&self, time_secs: f64, out: &mut Vec<f32>) {
        out.clear();
        let Some(last) = self.frames.len().checked_sub(1) else {
            return;
        };
        let position = (time_secs * f64::from(self.fps)).clamp(0.0, last as f64);
        let k = (position.floor() as usize).min(last);
        let next = (k + 1).min(last);
        let u = (position - k as f64) as f32;
        out.extend(
            self.frames[k]
                .iter()
                .zip(&self.frames[next])
                .map(|(a, b)| a + u * (b - a)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Material, Mesh, MorphTarget};

    fn rig() -> MorphRig {
        let mesh = Mesh::from_triangles(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]],
            vec![0, 1, 2],
            Material::new("skin", [1.0; 4], 0.5),
        )
        .unwrap();
        let t = |name: &str| MorphTarget {
            name: name.into(),
            indices: vec![0],
            deltas: vec![[0.0, 0.0, 1.0]],
        };
        MorphRig::new(mesh, vec![t("jawOpen"), t("mouthClose")]).unwrap()
    }

    #[test]
    fn channels_map_by_name_and_interpolate() {
        let motion = Motion::new(
            10.0,
            vec!["MouthClose".into(), "extra".into()],
            vec![vec![0.0, 1.0], vec![1.0, 1.0]],
        )
        .unwrap();
        let m = RigMotion::new(&motion, &rig());
        assert_eq!(m.unused_channels, vec!["extra".to_string()]);
        let mut w = Vec::new();
        m.weights_at(0.05, &mut w);
        assert!((w[1] - 0.5).abs() < 1e-6 && w[0] == 0.0, "{w:?}");
        m.weights_at(-1.0, &mut w);
        assert_eq!(w, vec![0.0, 0.0]);
        m.weights_at(9.0, &mut w);
        assert_eq!(w, vec![0.0, 1.0]);
        assert_eq!(m.frame_at(0.1), 1);
        assert_eq!(m.frame_at(0.0999), 0);
        assert_eq!(m.frame_at(50.0), 1);
    }
}
