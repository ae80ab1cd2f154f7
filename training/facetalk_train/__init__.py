"""facetalk training: the paper's two stages in PyTorch.

Modules follow the data flow audio → features → codes → motion:

- ``features``: the log-mel front end (also re-implemented in Rust).
- ``models.vqvae``: stage 1, the VQ-VAE motion prior (eqs. 1–3) with a causal decoder.
- ``models.speech_encoder``: log-mel encoder with bounded look-ahead; wav2vec 2.0 (HF layout).
- ``models.stage2``: speech → codes → motion (eqs. 4–5), and the ``no_codebook`` ablation.
- ``models.voca_style``: the frame-wise one-stage ablation.
- ``data``: facetalk corpus and VOCASET layouts.
- ``train_stage1`` / ``train_stage2``: training CLIs (CPU, GPU, DDP via torchrun).
- ``export``: safetensors + JSON for the Rust runtime; ``make_parity_fixtures``: Rust parity data.
- ``evaluate``: LVE, FDD, bilabial closure; ``results/ablations.json``.
"""
