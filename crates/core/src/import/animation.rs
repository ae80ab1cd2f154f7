//! Blendshape animations in glTF/GLB files: the morph-target `weights` channels of a file's first
//! animation that has any, sampled onto a uniform frame grid as a [`Motion`].

use std::path::Path;

use gltf::accessor::DataType::{F32, I8, I16, U8, U16};
use gltf::accessor::Dimensions::Scalar;

use super::ImportError;
use super::gltf::{check_accessor, load_buffers, open_gltf, target_names};
use crate::motion::Motion;

/// Frame rate used when a file's keyframes are not evenly spaced.
pub const RESAMPLE_FPS: f32 = 30.0;

/// The most weights (frames × targets) an imported animation may hold: 256 MB, eleven hours of
/// the 52 ARKit targets at 30 fps. Longer animations are refused rather than allocated.
pub const MAX_ANIMATION_WEIGHTS: usize = 1 << 26;

/// One `weights` channel: keyframe times and, per keyframe, a weight per target of the mesh.
struct WeightsChannel {
    names: Vec<String>,
    times: Vec<f32>,
    /// `times.len()` rows of `names.len()` weights.
    values: Vec<Vec<f32>>,
    step: bool,
}

impl WeightsChannel {
    /// The weights at time `t`: held before the first and after the last keyframe, linear (or
    /// step) in between.
    fn sample(&self, t: f32) -> &[f32] {
        let after = self.times.partition_point(|&k| k <= t);
        &self.values[after.saturating_sub(1)]
    }

    fn sample_linear(&self, t: f32) -> Vec<f32> {
        let after = self.times.partition_point(|&k| k <= t);
        if self.step || after == 0 || after >= self.times.len() {
            return self.sample(t).to_vec();
        }
        let (t0, t1) = (self.times[after - 1], self.times[after]);
        let u = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        self.values[after - 1]
            .iter()
            .zip(&self.values[after])
            .map(|(a, b)| a + u * (b - a))
            .collect()
    }
}

/// Reads the blendshape animation of a `.gltf`/`.glb` file, if it has one.
///
/// The first animation with `weights` channels is used. Each channel's values are named by its
/// node's `mesh.extras.targetNames` (`target_N` without names); channels of several meshes are
/// united by name (the first channel to name a target wins). Evenly spaced keyframes keep their
/// rate; others are resampled at [`RESAMPLE_FPS`]. `CUBICSPLINE` channels use their keyframe
/// values (tangents are ignored).
pub fn parse_gltf_animation(bytes: &[u8], path: &Path) -> Result<Option<Motion>, ImportError> {
    let document = open_gltf(bytes, path)?;
    let buffers = load_buffers(&document, path)?;
    for animation in document.animations() {
        let mut channels = Vec::new();
        for channel in animation.channels() {
            if channel.target().property() != gltf::animation::Property::MorphTargetWeights {
                continue;
            }
            let Some(mesh) = channel.target().node().mesh() else {
                continue;
            };
            let count = mesh
                .primitives()
                .map(|p| p.morph_targets().len())
                .max()
                .unwrap_or(0);
            if count == 0 {
                continue;
            }
            let mut names = target_names(&mesh);
            names.resize_with(count, String::new);
            for (i, name) in names.iter_mut().enumerate() {
                if name.is_empty() {
                    *name = format!("target_{i}");
                }
            }
            let sampler = channel.sampler();
            check_accessor(&sampler.input(), &[Scalar], &[F32], "keyframe times", path)?;
            check_accessor(
                &sampler.output(),
                &[Scalar],
                &[I8, U8, I16, U16, F32],
                "morph target weights",
                path,
            )?;
            let reader = channel.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let times: Vec<f32> = reader
                .read_inputs()
                .ok_or_else(|| ImportError::invalid(path, "an animation sampler has no input"))?
                .collect();
            let flat: Vec<f32> = match reader.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::MorphTargetWeights(w)) => {
                    w.into_f32().collect()
                }
                _ => {
                    return Err(ImportError::invalid(
                        path,
                        "a weights channel has no weight output",
                    ));
                }
            };
            let interpolation = channel.sampler().interpolation();
            let cubic = interpolation == gltf::animation::Interpolation::CubicSpline;
            let per_key = if cubic { 3 * count } else { count };
            if times.is_empty() || flat.len() != times.len() * per_key {
                return Err(ImportError::invalid(
                    path,
                    format!(
                        "a weights channel has {} values for {} keyframes of {count} targets",
                        flat.len(),
                        times.len()
                    ),
                ));
            }
            if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
                return Err(ImportError::invalid(
                    path,
                    "animation keyframe times are not increasing",
                ));
            }
            let values = flat
                .chunks_exact(per_key)
                .map(|key| {
                    // A cubic-spline keyframe is (in-tangent, value, out-tangent).
                    let value = if cubic { &key[count..2 * count] } else { key };
                    value.to_vec()
                })
                .collect();
            channels.push(WeightsChannel {
                names,
                times,
                values,
                step: interpolation == gltf::animation::Interpolation::Step,
            });
        }
        if !channels.is_empty() {
            return to_motion(&channels, path).map(Some);
        }
    }
    Ok(None)
}

/// Samples every channel on one frame grid.
fn to_motion(channels: &[WeightsChannel], path: &Path) -> Result<Motion, ImportError> {
    let first = &channels[0];
    let fps = uniform_rate(&first.times).unwrap_or(RESAMPLE_FPS);
    let end = channels
        .iter()
        .filter_map(|c| c.times.last().copied())
        .fold(0.0f32, f32::max);
    let mut names: Vec<String> = Vec::new();
    // For each output name: the channel and the target index within it.
    let mut sources: Vec<(usize, usize)> = Vec::new();
    for (c, channel) in channels.iter().enumerate() {
        for (i, name) in channel.names.iter().enumerate() {
            if !names.contains(name) {
                names.push(name.clone());
                sources.push((c, i));
            }
        }
    }
    let frames = f64::from(end) * f64::from(fps) + 1.0;
    if frames * names.len() as f64 > MAX_ANIMATION_WEIGHTS as f64 {
        return Err(ImportError::invalid(
            path,
            format!(
                "the animation is too long: {frames:.0} frames of {} targets ({end} s at {fps} fps); at most {MAX_ANIMATION_WEIGHTS} weights are read",
                names.len()
            ),
        ));
    }
    let frame_count = (end * fps).round() as usize + 1;
    let frames = (0..frame_count)
        .map(|k| {
            let t = k as f32 / fps;
            let rows: Vec<Vec<f32>> = channels.iter().map(|c| c.sample_linear(t)).collect();
            sources.iter().map(|&(c, i)| rows[c][i]).collect()
        })
        .collect();
    Motion::new(fps, names, frames).map_err(|e| ImportError::invalid(path, e.0))
}

/// `1 / Δt` when keyframes are evenly spaced (within 0.1 % of the mean step) from time 0.
fn uniform_rate(times: &[f32]) -> Option<f32> {
    if times.len() < 2 || times[0].abs() > 1e-6 {
        return None;
    }
    let mean = (times[times.len() - 1] - times[0]) / (times.len() - 1) as f32;
    if mean <= 0.0 {
        return None;
    }
    let even = times
        .windows(2)
        .all(|w| ((w[1] - w[0]) - mean).abs() <= 1e-3 * mean);
    even.then(|| 1.0 / mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_rates_are_recognised() {
        let times: Vec<f32> = (0..31).map(|k| k as f32 / 30.0).collect();
        let fps = uniform_rate(&times).unwrap();
        assert!((fps - 30.0).abs() < 1e-3);
        assert_eq!(uniform_rate(&[0.0, 0.1, 0.3]), None);
        assert_eq!(uniform_rate(&[0.5, 0.6]), None);
    }

    #[test]
    fn channels_interpolate_and_hold() {
        let channel = WeightsChannel {
            names: vec!["a".into()],
            times: vec![0.0, 1.0],
            values: vec![vec![0.0], vec![1.0]],
            step: false,
        };
        assert_eq!(channel.sample_linear(0.25), vec![0.25]);
        assert_eq!(channel.sample_linear(2.0), vec![1.0]);
        let step = WeightsChannel {
            step: true,
            ..channel
        };
        assert_eq!(step.sample_linear(0.75), vec![0.0]);
    }
}
