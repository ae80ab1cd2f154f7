import json
import os
import subprocess
import sys

from conftest import TINY_PRIOR, TRAINING


def test_ddp_two_cpu_processes(corpus_dir, tmp_path):
    cfg = {"seed": 0, "out_dir": str(tmp_path / "ddp"), "data": {"root": str(corpus_dir), "crop_frames": 30},
           "model": TINY_PRIOR, "train": {"batch_size": 2, "lr": 1e-3, "max_steps": 3, "log_every": 1, "restart_every": 2}}
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg))
    env = dict(os.environ, PYTHONPATH=str(TRAINING), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "facetalk_train.train_stage1", "--config", str(path)]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(l) for l in (tmp_path / "ddp" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "loss" in r] == [1, 2, 3]
    assert (tmp_path / "ddp" / "checkpoint.pt").exists()
