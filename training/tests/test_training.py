import json

import torch

from conftest import TINY_PRIOR
from facetalk_train import train_stage1


def losses(run_dir, key="loss"):
    rows = [json.loads(l) for l in (run_dir / "log.jsonl").read_text().splitlines()]
    return [r[key] for r in rows if key in r and "step" in r and not any(k.startswith("val_") for k in r)]


def test_stage1_loss_falls(trained):
    rec = losses(trained["stage1"], "rec_loss")
    assert rec[-1] < 0.8 * rec[0], rec
    rows = [json.loads(l) for l in (trained["stage1"] / "log.jsonl").read_text().splitlines()]
    assert any("perplexity" in r for r in rows) and any("restarted_codes" in r for r in rows)


def test_stage2_losses_fall(trained):
    for system in ("two_stage", "no_codebook", "voca_style"):
        loss = losses(trained[system])
        assert loss[-1] < 0.7 * loss[0], (system, loss)
    assert "reg_loss" in json.loads((trained["two_stage"] / "log.jsonl").read_text().splitlines()[0])


def test_stage2_prior_stays_frozen(trained):
    s1 = torch.load(trained["stage1"] / "checkpoint.pt", weights_only=False)["model"]
    s2 = torch.load(trained["two_stage"] / "checkpoint.pt", weights_only=False)["model"]
    for k, v in s1.items():
        if k != "quantizer.usage":
            assert torch.equal(s2["prior." + k], v), k


def test_resume_is_exact(corpus_dir, tmp_path):
    def cfg(out, steps):
        return {"seed": 3, "out_dir": str(out), "data": {"root": str(corpus_dir), "crop_frames": 30}, "model": TINY_PRIOR,
                "train": {"batch_size": 4, "lr": 1e-3, "max_steps": steps, "log_every": 5, "restart_every": 4}}

    train_stage1.main(cfg(tmp_path / "straight", 10))
    train_stage1.main(cfg(tmp_path / "resumed", 6))
    train_stage1.main(cfg(tmp_path / "resumed", 10), resume=True)
    a = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_final_step_is_validated_when_it_is_not_a_multiple_of_val_every(corpus_dir, tmp_path):
    # 800 steps with val_every 500 used to leave best.pt at step 500 (the vertex prior of the
    # first results table was that one).
    cfg = {"seed": 0, "out_dir": str(tmp_path / "s1"), "data": {"root": str(corpus_dir), "crop_frames": 30},
           "model": TINY_PRIOR, "train": {"batch_size": 4, "lr": 1e-3, "max_steps": 7, "log_every": 5, "val_every": 5}}
    train_stage1.main(cfg)
    rows = [json.loads(l) for l in (tmp_path / "s1" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "val_loss" in r] == [5, 7]
    best = torch.load(tmp_path / "s1" / "best.pt", weights_only=False)
    assert best["best"] == min(r["val_loss"] for r in rows if "val_loss" in r)


def test_causal_frontend_prior_is_fitted_and_exported(corpus_dir, tmp_path):
    from facetalk_train import train_stage2
    from facetalk_train.export import export_checkpoint, load_exported

    from conftest import TINY_STAGE2

    cfg = {"seed": 0, "out_dir": str(tmp_path / "nc"), "data": {"root": str(corpus_dir), "crop_frames": 30,
           "frontend": {"normalization": "causal"}}, "model": dict(TINY_STAGE2, system="no_codebook"),
           "train": {"batch_size": 4, "max_steps": 2, "log_every": 1}}
    train_stage2.main(cfg)
    _, config = load_exported(export_checkpoint(tmp_path / "nc" / "checkpoint.pt", tmp_path / "x"))
    fr = config["frontend"]
    assert fr["normalization"] == "causal" and len(fr["prior_mean"]) == 80 and min(fr["prior_var"]) > 0


def test_wav2vec2_and_two_pass_training_run(corpus_dir, trained, tmp_path):
    from facetalk_train import train_stage2

    from conftest import TINY_STAGE2

    w2v = {"type": "wav2vec2", "conv_dim": [16] * 7, "hidden_size": 16, "num_hidden_layers": 1,
           "num_attention_heads": 2, "intermediate_size": 32, "num_conv_pos_embeddings": 8,
           "num_conv_pos_embedding_groups": 2, "hidden_dropout": 0.0}
    for name, model in {"w2v": dict(TINY_STAGE2, encoder=w2v), "two_pass": dict(TINY_STAGE2, feedback="two_pass")}.items():
        cfg = {"seed": 0, "out_dir": str(tmp_path / name), "data": {"root": str(corpus_dir), "crop_frames": 30},
               "stage1_checkpoint": str(trained["stage1"] / "checkpoint.pt"), "model": model,
               "train": {"batch_size": 2, "max_steps": 3, "log_every": 1}}
        train_stage2.main(cfg)
        rows = [json.loads(l) for l in (tmp_path / name / "log.jsonl").read_text().splitlines()]
        assert len([r for r in rows if "loss" in r]) == 3 and all(r["loss"] == r["loss"] for r in rows if "loss" in r)


def test_stage1_prior_does_not_collapse(trained, corpus_dir):
    """The reconstruction follows the motion over time (a collapsed prior outputs a constant)."""
    from facetalk_train.data import Corpus, DataConfig, MotionDataset, collate
    from facetalk_train.models import VQVAE, VQVAEConfig

    state = torch.load(trained["stage1"] / "checkpoint.pt", weights_only=False)
    vq = VQVAE(VQVAEConfig(**state["model_config"]))
    vq.load_state_dict(state["model"])
    vq.eval()
    ds = MotionDataset(Corpus(DataConfig(root=str(corpus_dir))), "train")
    ratios = []
    with torch.no_grad():
        for i in range(4):
            gt = collate([ds[i]])["motion"]
            recon, stats = vq(gt)
            ratios.append(float(recon.var(1).sum() / gt.var(1).sum()))
    print("variance ratios", ratios)
    assert sum(ratios) / len(ratios) > 0.2, ratios
