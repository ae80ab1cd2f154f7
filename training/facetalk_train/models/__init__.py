"""Models: stage 1 (``vqvae``), speech encoders, stage 2 and the ablations."""

from .speech_encoder import LogMelEncoderConfig, LogMelSpeechEncoder, Wav2Vec2Config, Wav2Vec2SpeechEncoder
from .stage2 import SpeechToMotion, Stage2Config
from .voca_style import VocaStyle, VocaStyleConfig
from .vqvae import VQVAE, VQVAEConfig


def build_model(cfg: dict, prior: VQVAE | None = None):
    """A stage-2-level model from its config dict (``system``: two_stage | no_codebook | voca_style)."""
    system = cfg.get("system", "two_stage")
    if system == "voca_style":
        return VocaStyle(VocaStyleConfig(**cfg))
    return SpeechToMotion(Stage2Config(**cfg), prior=prior)


__all__ = [
    "VQVAE", "VQVAEConfig", "SpeechToMotion", "Stage2Config", "VocaStyle", "VocaStyleConfig",
    "LogMelEncoderConfig", "LogMelSpeechEncoder", "Wav2Vec2Config", "Wav2Vec2SpeechEncoder", "build_model",
]
