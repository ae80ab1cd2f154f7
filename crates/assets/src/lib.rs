//! # facetalk-assets
//!
//! The data every facetalk install carries, compiled in so that `cargo install` needs no data
//! files:
//!
//! - the default head, built from MakeHuman's CC0 hm08 base mesh and the CC0 "Face Units" ARKit
//!   targets by Mika Suominen (`training/assets/make_default_head.py`; attribution in
//!   `face/ATTRIBUTION.md`), and its vertex regions;
//! - the default speech model, trained by facetalk's own pipeline (`training/reproduce.sh`; model
//!   card in `model/MODEL_CARD.md`).
//!
//! This crate holds bytes only; `facetalk` parses them (`facetalk::assets`).

/// The default head as GLB bytes (`assets/face/default_head.glb`): 52 ARKit morph targets, metres,
/// +Y up, facing +Z.
pub const DEFAULT_HEAD_GLB: &[u8] = include_bytes!("../face/default_head.glb");

/// The default head's named vertex regions as JSON (`assets/face/regions.json`).
pub const DEFAULT_HEAD_REGIONS_JSON: &str = include_str!("../face/regions.json");

/// The default speech model's configuration (`assets/model/model.json`).
pub const DEFAULT_MODEL_JSON: &str = include_str!("../model/model.json");

/// The default speech model's weights in safetensors (`assets/model/model.safetensors`), at an
/// 8-byte-aligned address: safetensors aligns each tensor's data to its element size within the
/// file, so the tensors can then be read in place.
pub const DEFAULT_MODEL_WEIGHTS: &[u8] = {
    const ALIGNED: &Aligned<[u8]> = &Aligned(*include_bytes!("../model/model.safetensors"));
    &ALIGNED.0
};

/// Bytes starting at an 8-byte-aligned address.
#[repr(C, align(8))]
struct Aligned<B: ?Sized>(B);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_weights_are_aligned() {
        assert_eq!(DEFAULT_MODEL_WEIGHTS.as_ptr() as usize % 8, 0);
    }

    #[test]
    fn the_files_are_what_they_claim() {
        assert_eq!(
            &DEFAULT_HEAD_GLB[..4],
            b"glTF",
            "a GLB starts with its magic"
        );
        assert!(DEFAULT_HEAD_REGIONS_JSON.trim_start().starts_with('{'));
        assert!(DEFAULT_MODEL_JSON.trim_start().starts_with('{'));
        // safetensors: an 8-byte little-endian header length, then a JSON header.
        let header = u64::from_le_bytes(DEFAULT_MODEL_WEIGHTS[..8].try_into().unwrap());
        assert!(header > 0 && (header as usize) < DEFAULT_MODEL_WEIGHTS.len());
        assert_eq!(DEFAULT_MODEL_WEIGHTS[8], b'{');
    }
}
