//! `facetalk_train.models.vqvae`, the parts inference reads: the quantizer (eq. 1, the core
//! [`Codebook`]) and the **causal** prior decoder, run one frame at a time with a key/value cache
//! (`PriorDecoder.step`): `input_proj` → causal conv (`k − 1` zeros on the left) → leaky ReLU →
//! causal layers (ALiBi `−m_h·(t − j)`, window `decoder_window`) → `norm` → `output_proj`.

use facetalk_core::ops::InvariantLinear;
use facetalk_core::{Codebook, Tensor, Weights};

use super::config::VqVaeConfig;
use super::layers::{
    Band, Bias, Distance, EncoderLayer, EncoderLayerState, LN_EPS, load_linear, neg_alibi_slopes,
    norm_rows,
};
use crate::models::ModelError;
use crate::models::layers::LayerNorm;

/// The stage-1 prior: quantizer and causal decoder (`prior.*`).
#[derive(Debug)]
pub struct Prior {
    cfg: VqVaeConfig,
    codebook: Codebook,
    input_proj: InvariantLinear,
    /// `decoder.conv` as a linear map of the window `[C_in, k]` flattened channel-major.
    conv: InvariantLinear,
    layers: Vec<EncoderLayer>,
    norm: LayerNorm,
    output_proj: InvariantLinear,
    neg_slopes: Vec<f32>,
}

/// The state of a step-by-step decode: the convolution's last `k − 1` inputs and each layer's
/// state.
#[derive(Debug)]
pub struct PriorState {
    /// `[C_in, k − 1]`, oldest first per channel.
    conv: Vec<f32>,
    layers: Vec<EncoderLayerState>,
}

impl PriorState {
    /// Positions held in each layer's key/value cache.
    pub fn held(&self) -> Vec<usize> {
        self.layers.iter().map(EncoderLayerState::held).collect()
    }
}

impl Prior {
    /// Loads `prior.quantizer.codebook` and `prior.decoder.*`.
    pub fn load(w: &Weights, cfg: &VqVaeConfig) -> Result<Self, ModelError> {
        let p = w.prefix("prior");
        let d = p.pp("decoder");
        let (h, k) = (cfg.hidden, cfg.conv_kernel);
        let codebook = Codebook::new(
            p.pp("quantizer")
                .get("codebook", &[cfg.codebook_size, cfg.zquant_dim])?,
        )?;
        let conv_w = d
            .pp("conv")
            .get("weight", &[h, h, k])?
            .reshape([h, h * k])?;
        let conv_b = d.pp("conv").get("bias", &[h])?;
        Ok(Self {
            codebook,
            input_proj: load_linear(&d.pp("input_proj"), cfg.code_frame_dim(), h, true)?,
            conv: InvariantLinear::new(&conv_w, Some(&conv_b))?,
            layers: (0..cfg.decoder_layers)
                .map(|i| EncoderLayer::load(&d.pp("layers").pp(i), h, cfg.n_heads, cfg.d_ff))
                .collect::<Result<_, _>>()?,
            norm: LayerNorm::load(&d.pp("norm"), h, LN_EPS)?,
            output_proj: load_linear(&d.pp("output_proj"), h, cfg.motion_dim, true)?,
            neg_slopes: neg_alibi_slopes(cfg.n_heads),
            cfg: cfg.clone(),
        })
    }

    /// `fq·zdim`, the code features of one frame.
    pub fn code_frame_dim(&self) -> usize {
        self.cfg.code_frame_dim()
    }

    /// Quantizes one frame's features `[fq·zdim]`: the `fq` code indices and their entries
    /// concatenated.
    pub fn quantize(&self, features: &[f32]) -> Result<(Vec<usize>, Vec<f32>), ModelError> {
        let z = Tensor::from_vec(
            [self.cfg.face_quan_num, self.cfg.zquant_dim],
            features.to_vec(),
        )?;
        let q = self.codebook.quantize(&z)?;
        Ok((q.indices, q.vectors.into_vec()))
    }

    /// A fresh decode (zeros in the convolution window, empty caches).
    pub fn start(&self) -> PriorState {
        PriorState {
            conv: vec![0.0; self.cfg.hidden * (self.cfg.conv_kernel - 1)],
            layers: self
                .layers
                .iter()
                .map(|_| EncoderLayerState::default())
                .collect(),
        }
    }

    /// `PriorDecoder.step`: frame `t`'s quantized codes `[fq·zdim]` → its motion `[D]`.
    pub fn step(&self, state: &mut PriorState, zq: &[f32]) -> Result<Vec<f32>, ModelError> {
        let (h, k) = (self.cfg.hidden, self.cfg.conv_kernel);
        let x = self.input_proj.forward(zq)?;
        let mut window = Vec::with_capacity(h * k);
        for (c, &xc) in x.iter().enumerate() {
            window.extend_from_slice(&state.conv[c * (k - 1)..(c + 1) * (k - 1)]);
            window.push(xc);
        }
        let mut y = self.conv.forward(&window)?;
        for (c, past) in state.conv.chunks_exact_mut((k - 1).max(1)).enumerate() {
            if k > 1 {
                past.copy_from_slice(&window[c * k + 1..(c + 1) * k]);
            }
        }
        let slope = self.cfg.leaky_slope;
        for v in &mut y {
            if *v < 0.0 {
                *v *= slope;
            }
        }
        let band = Band {
            past: self.cfg.decoder_window,
            future: Some(0),
            bias: Some(Bias {
                neg_slopes: &self.neg_slopes,
                distance: Distance::Past,
            }),
        };
        for (layer, layer_state) in self.layers.iter().zip(&mut state.layers) {
            y = layer.push(layer_state, &y, false, band)?;
        }
        Ok(self
            .output_proj
            .forward(&norm_rows(&self.norm, &y, self.cfg.hidden)?)?)
    }
}
