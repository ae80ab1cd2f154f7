"""Festival: diphone voices kal_diphone (festvox-kallpc16k), ked_diphone (festvox-kdlpc16k) and
the HTS voice cmu_us_slt_arctic_hts. One festival process per batch runs a generated Scheme
script that synthesises each utterance, saves its wave and writes the Segment relation (phone
name and end time) to a file; HTS rewrites the segment ends with its own state durations."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from ..arpabet import tidy
from ..audio import pitch_shift, read_wav, to_16k
from . import EngineMissing, Job, Result
from .festvox_phones import segments_from_ends

HTS = {"cmu_us_slt_arctic_hts"}
# int_lr_params of the diphone voices (their own files: target_f0_mean / std).
DIPHONE_F0 = {"kal_diphone": (105.0, 14.0), "ked_diphone": (105.0, 15.0)}


def available() -> bool:
    return shutil.which("festival") is not None


def scheme_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def utterance_scheme(job: Job, wav: Path, seg: Path) -> str:
    """Scheme for one utterance: set rate and pitch, synthesise, save wave and segments."""
    lines = []
    if job.voice in HTS:
        # -r: speech speed (> 1 faster). Festival's HTS module ignores -fm (half-tones), so the
        # pitch is shifted with sox afterwards.
        lines.append(
            f"(set! hts_engine_params (append cmu_us_slt_arctic_hts::hts_engine_params "
            f"(list (list \"-r\" {1 / job.stretch:.4f}))))")
    else:
        mean, std = DIPHONE_F0.get(job.voice, (105.0, 14.0))
        f = 2 ** (job.semitones / 12)
        lines.append(f"(Parameter.set 'Duration_Stretch {job.stretch:.4f})")
        lines.append(
            f"(set! int_lr_params '((target_f0_mean {mean * f:.2f}) (target_f0_std "
            f"{std * f * job.pitch_range:.2f}) (model_f0_mean 170) (model_f0_std 34)))")
    lines += [
        f"(set! utt (utt.synth (Utterance Text {scheme_string(job.text)})))",
        f"(utt.save.wave utt {scheme_string(str(wav))} 'riff)",
        f"(set! fd (fopen {scheme_string(str(seg))} \"w\"))",
        "(mapcar (lambda (s) (format fd \"%s\\t%f\\n\" (item.name s) (item.feat s \"end\")))"
        " (utt.relation.items utt 'Segment))",
        "(fclose fd)",
    ]
    return "\n".join(lines)


def script(voice: str, jobs_paths: list[tuple[Job, Path, Path]]) -> str:
    body = [f"(voice_{voice})"]
    body += [utterance_scheme(j, w, s) for j, w, s in jobs_paths]
    return "\n".join(body) + "\n"


def parse_segments(text: str) -> list[tuple[str, float]]:
    """Lines ``phone<TAB>end`` (as the script writes the Segment relation) -> (phone, end)."""
    pairs = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 2:
            pairs.append((parts[0], float(parts[1])))
    return pairs


def synthesize(jobs: list[Job], workdir: Path) -> list[Result]:
    if not available():
        raise EngineMissing("festival is not installed (apt-get install festival festvox-kallpc16k "
                            "festvox-kdlpc16k festvox-us-slt-hts)")
    results: list[Result] = []
    by_voice: dict[str, list[int]] = {}
    for i, j in enumerate(jobs):
        by_voice.setdefault(j.voice, []).append(i)
    out: dict[int, Result] = {}
    for voice, idx in by_voice.items():
        paths = [(jobs[i], workdir / f"{jobs[i].key or i}_f.wav", workdir / f"{jobs[i].key or i}_f.seg")
                 for i in idx]
        scm = workdir / f"festival_{voice}.scm"
        scm.write_text(script(voice, paths))
        r = subprocess.run(["festival", "-b", str(scm)], capture_output=True, text=True)
        for i, (job, wav, seg) in zip(idx, paths):
            if not wav.exists() or not seg.exists():
                raise RuntimeError(f"festival produced nothing for {job.text!r}: {r.stderr[-2000:]}")
            raw = seg.read_text()
            x, rate = read_wav(wav)
            audio = to_16k(x, rate, workdir, job.key or str(i))
            if job.voice in HTS and abs(job.semitones) > 0.05:
                audio = pitch_shift(audio, job.semitones, workdir, job.key or str(i))
            segs = tidy(segments_from_ends(parse_segments(raw)), len(audio) / 16000)
            out[i] = Result(audio, segs, raw.strip())
            wav.unlink()
            seg.unlink()
        scm.unlink()
    results = [out[i] for i in range(len(jobs))]
    return results
