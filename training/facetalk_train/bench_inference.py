"""Times ``inference.animate`` (``model.generate``, PyTorch eager) on an exported model: the reference
the Rust benchmark (``cargo bench -p facetalk --bench two_stage``) runs as a subprocess.

Usage: ``python -m facetalk_train.bench_inference MODEL_DIR AUDIO.f32 --threads N [--repeat R]
[--motion-out OUT.f32]``, where ``AUDIO.f32`` holds raw little-endian float32 samples at 16 kHz.
Prints one JSON line: ``seconds`` (wall time of the fastest of the repeats), ``cpu_seconds`` (the
least process CPU time of a repeat, all threads), ``frames``, ``threads``, and the peak resident
memory ``vm_hwm_kib`` of this process after the runs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from .export import load_exported
from .inference import animate


def peak_rss_kib() -> int | None:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model_dir")
    parser.add_argument("audio")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--style", type=int, default=0)
    parser.add_argument("--motion-out", help="write the motion [T, D] as raw float32 here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, config = load_exported(args.model_dir)
    samples = np.fromfile(args.audio, dtype="<f4")
    best = best_cpu = float("inf")
    motion = None
    for _ in range(args.repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        motion = animate(model, config, samples, args.style)
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    if args.motion_out:
        np.ascontiguousarray(motion, dtype="<f4").tofile(args.motion_out)
    print(json.dumps({"seconds": best, "cpu_seconds": best_cpu, "frames": int(motion.shape[0]),
                      "threads": torch.get_num_threads(),
                      "vm_hwm_kib": peak_rss_kib()}))


if __name__ == "__main__":
    main()
