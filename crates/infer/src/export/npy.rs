//! NumPy `.npy` arrays of a motion: `T × C` blendshape weights, or `T × V × 3` vertex positions of a
//! rig posed by the motion (float32, C order).

use facetalk_core::{MeshError, MorphRig, Motion};

/// `T × C` float32 weights in the motion's channel order.
pub fn weights_npy(motion: &Motion) -> std::io::Result<Vec<u8>> {
    let shape = [motion.frames.len() as u64, motion.names.len() as u64];
    encode(&shape, motion.frames.iter().flatten().copied())
}

/// `T × V × 3` float32 positions of `rig` posed by `motion` (channels matched by name).
pub fn vertices_npy(rig: &MorphRig, motion: &Motion) -> Result<Vec<u8>, MeshError> {
    let (frames, _) = motion.remap(&rig.target_names());
    let mut positions = Vec::with_capacity(frames.len() * rig.mesh.vertex_count() * 3);
    let mut posed = Vec::new();
    for weights in &frames {
        rig.pose_into(weights, &mut posed)?;
        positions.extend(posed.iter().flatten());
    }
    let shape = [frames.len() as u64, rig.mesh.vertex_count() as u64, 3];
    encode(&shape, positions.into_iter()).map_err(|e| MeshError(e.to_string()))
}

/// `T × V × 3` float32 positions given frame by frame (`positions` holds `T·V` points).
pub fn positions_npy(positions: &[[f32; 3]], vertex_count: usize) -> std::io::Result<Vec<u8>> {
    let frames = positions.len() / vertex_count.max(1);
    let shape = [frames as u64, vertex_count as u64, 3];
    encode(&shape, positions.iter().flatten().copied())
}

fn encode(shape: &[u64], values: impl Iterator<Item = f32>) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    use npyz::WriterBuilder;
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut bytes)
        .begin_nd()?;
    writer.extend(values)?;
    writer.finish()?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_round_trip() {
        let motion = Motion::new(
            30.0,
            vec!["a".into(), "b".into()],
            vec![vec![0.1, 0.2], vec![0.3, 0.4], vec![0.5, 0.6]],
        )
        .unwrap();
        let bytes = weights_npy(&motion).unwrap();
        let array = npyz::NpyFile::new(&bytes[..]).unwrap();
        assert_eq!(array.shape(), &[3, 2]);
        let values: Vec<f32> = array.into_vec().unwrap();
        assert_eq!(values, vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    }
}
