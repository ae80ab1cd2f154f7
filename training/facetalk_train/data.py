"""Datasets: the facetalk corpus (issue 3) and the VOCASET layout, at the motion rate (30 fps).

Layouts (all names configurable in ``DataConfig``):

- ``facetalk``: ``wav/<id>.wav`` (16 kHz mono), ``motion/<id>.npy`` (T×52 ARKit weights, 30 fps, in
  canonical order unless ``blendshape_names_file`` names the columns), ``vertices_npy/<id>.npy``
  (T×V·3 positions), a neutral template, ``manifest.jsonl`` (one object per utterance with ``id``,
  ``speaker``, ``voice``, ``style``, ``text``, ``duration``; optional ``split`` and ``phones``).
- ``vocaset``: ``wav/<subject>_<seq>.wav``, ``vertices_npy/<subject>_<seq>.npy`` at 60 fps (taken
  every second frame, as FaceFormer/CodeTalker), ``templates.pkl`` (subject → [5023, 3]); no
  manifest needed (subject = ``"_".join(stem.split("_")[:-1])``); without split files, the
  FaceFormer/CodeTalker subject split.

Ids ``<speaker>_<seq>``. Splits: ``<splits_dir>/<name>.txt`` (one id per line) if it exists, else the
manifest's ``split`` field (a name or a list of names), else (VOCASET) the standard split.

Motion spaces: ``arkit52`` (weights; with ``mouth_close = "seal_fraction"`` the mouthClose column is
the seal fraction of ``arkit.encode_seal``) or ``vertices`` (positions minus the speaker's template,
flattened ``V·3``, times ``motion_scale``). Audio is read as float32 mono (downmixed), resampled
to 16 kHz if needed (windowed sinc).

Crops for training: a window of ``crop_frames`` motion frames starting at a multiple of
``fps / gcd(fps, 100)`` (3 at 30 fps), so it starts exactly on a mel frame; the mel crop keeps
``mel_context`` frames of real audio (or zeros before the start) on the left, and the batch
records that offset (``mel_offset``) for the speech encoder's alignment.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import pickle
import struct
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from . import features as fe
from . import whisper
from .arkit import ARKIT_NAMES, canonical_index, encode_seal

# FaceFormer/CodeTalker's VOCASET split (subjects; sentences 1–40 train, 21–40 val/test).
VOCASET_TRAIN = [
    "FaceTalk_170728_03272_TA", "FaceTalk_170904_00128_TA", "FaceTalk_170725_00137_TA",
    "FaceTalk_170915_00223_TA", "FaceTalk_170811_03274_TA", "FaceTalk_170913_03279_TA",
    "FaceTalk_170904_03276_TA", "FaceTalk_170912_03278_TA",
]
VOCASET_VAL = ["FaceTalk_170811_03275_TA", "FaceTalk_170908_03277_TA"]
VOCASET_TEST = ["FaceTalk_170809_00138_TA", "FaceTalk_170731_00024_TA"]


@dataclass
class DataConfig:
    root: str = ""
    layout: str = "facetalk"  # facetalk | vocaset
    motion_space: str = "arkit52"  # arkit52 | vertices
    wav_dir: str = "wav"
    motion_dir: str = "motion"
    vertices_dir: str = "vertices_npy"
    manifest: str = "manifest.jsonl"
    splits_dir: str = "splits"
    template_file: str | None = None  # default: templates.pkl, template.npy, templates.npz, …
    blendshape_names_file: str | None = None  # json list / txt: column names of motion/*.npy
    source_fps: int | None = None  # default 30 (facetalk) or 60 (vocaset)
    fps: int = 30
    sample_rate: int = fe.SAMPLE_RATE
    style_key: str | None = None  # manifest field naming the style; default style (facetalk), speaker (vocaset)
    styles: list | None = None  # style names (index = embedding row); default: sorted train styles
    motion_scale: float = 1.0  # model units per data unit (e.g. 1000: metres → mm)
    mouth_close: str = "weight"  # arkit52: weight | seal_fraction (arkit.encode_seal)
    crop_frames: int | None = 120  # training crop (None: whole utterances)
    mel_context: int = 24  # mel frames of context kept on each side of a crop
    frontend: dict = field(default_factory=dict)  # FrontEndConfig fields
    # arkit52 + seal_fraction: stage-2 loss weight 1 + closure_weight·seal + open_weight·jawOpen
    # on each frame (the sealed-lip frames of /p b m/, the open frames of vowels count more); both
    # 0: every frame alike (no "frame_weight" in batches)
    closure_weight: float = 0.0
    open_weight: float = 0.0
    # arkit52, training only: the share of utterances that start with a lead-in of quiet (0.5–3 s
    # of digital silence or low noise, ``lead_in``) over their first frame held, when that frame
    # is at rest; a stream that starts in silence must rest (0: none)
    quiet_lead_in: float = 0.0
    needs_audio: bool = False  # keep raw samples (wav2vec2)
    needs_mel: bool = True

    def to_dict(self):
        return asdict(self)


@dataclass
class Utterance:
    id: str
    speaker: str
    style: str
    meta: dict


# ----------------------------------------------------------------------------------------------
# Quiet

QUIET_DBFS = (-90.0, -45.0)  # the level of quiet noise (RMS re full scale)
LEAD_IN_FRAMES = (15, 90)  # a lead-in's length in motion frames at 30 fps (0.5–3 s), a multiple of 3
LEAD_IN_REST = 0.05  # a first frame is at rest when no jaw or mouth weight exceeds this


def quiet(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of digital silence (p 1/3) or of white or brown noise at a level drawn from
    ``QUIET_DBFS``."""
    if rng.random() < 1 / 3:
        return np.zeros(n, np.float32)
    noise = rng.standard_normal(n)
    if rng.random() < 0.5:  # brown: integrated white, its drift removed
        noise = np.cumsum(noise)
        noise -= np.convolve(noise, np.ones(1601) / 1601, mode="same")
    noise /= max(float(np.sqrt(np.mean(noise ** 2))), 1e-12)
    return (noise * 10 ** (rng.uniform(*QUIET_DBFS) / 20)).astype(np.float32)


def lead_in(uid: str, share: float, motion: np.ndarray, names, fps: int, rate: int):
    """``(quiet samples, frames)`` to put before utterance ``uid``, or None: drawn from the id
    alone (so an utterance's features can be cached), for about ``share`` of the utterances whose
    first motion frame is at rest (``LEAD_IN_REST`` on the jaw and mouth channels, the seal
    fraction aside). Frames are a multiple of the step at which both the samples and the feature
    frames (``crop_alignment``) are whole, so the utterance after it keeps its alignment."""
    rng = np.random.default_rng(int(hashlib.sha256(f"lead-in:{uid}".encode()).hexdigest()[:12], 16))
    if rng.random() >= share or not len(motion):
        return None
    mouth = [i for i, n in enumerate(names) if n.startswith(("jaw", "mouth")) and n != "mouthClose"]
    if mouth and float(np.abs(motion[0, mouth]).max()) > LEAD_IN_REST:
        return None
    step = math.lcm(fps // math.gcd(fps, rate), crop_alignment(fps))
    frames = int(rng.integers(LEAD_IN_FRAMES[0] // step, LEAD_IN_FRAMES[1] // step + 1)) * step
    return quiet(frames * rate // fps, rng), frames


# ----------------------------------------------------------------------------------------------
# Audio files


def read_wav(path) -> tuple[np.ndarray, int]:
    """A RIFF/WAVE file as float32 mono samples in [-1, 1] (channels averaged) and its rate.
    PCM 8/16/24/32-bit and IEEE float 32/64, including WAVE_FORMAT_EXTENSIBLE."""
    data = Path(path).read_bytes()
    if data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise ValueError(f"{path}: not a RIFF/WAVE file")
    pos, fmt, pcm = 12, None, None
    while pos + 8 <= len(data):
        cid, size = data[pos : pos + 4], struct.unpack("<I", data[pos + 4 : pos + 8])[0]
        body = data[pos + 8 : pos + 8 + size]
        if cid == b"fmt ":
            tag, channels, rate, _, _, bits = struct.unpack("<HHIIHH", body[:16])
            if tag == 0xFFFE and len(body) >= 26:
                tag = struct.unpack("<H", body[24:26])[0]
            fmt = (tag, channels, rate, bits)
        elif cid == b"data":
            pcm = body
        pos += 8 + size + (size & 1)
    if fmt is None or pcm is None:
        raise ValueError(f"{path}: missing fmt or data chunk")
    tag, channels, rate, bits = fmt
    width = bits // 8
    pcm = pcm[: len(pcm) // (width * channels) * width * channels]
    if tag == 3 and bits in (32, 64):
        x = np.frombuffer(pcm, dtype="<f4" if bits == 32 else "<f8").astype(np.float64)
    elif tag == 1 and bits == 8:
        x = (np.frombuffer(pcm, dtype=np.uint8).astype(np.float64) - 128.0) / 128.0
    elif tag == 1 and bits == 16:
        x = np.frombuffer(pcm, dtype="<i2").astype(np.float64) / 32768.0
    elif tag == 1 and bits == 24:
        b = np.frombuffer(pcm, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        x = np.where(v >= 1 << 23, v - (1 << 24), v).astype(np.float64) / float(1 << 23)
    elif tag == 1 and bits == 32:
        x = np.frombuffer(pcm, dtype="<i4").astype(np.float64) / 2147483648.0
    else:
        raise ValueError(f"{path}: unsupported WAVE format {tag} with {bits} bits")
    x = x.reshape(-1, channels).mean(axis=1)
    return x.astype(np.float32), rate


def write_wav(path, samples, rate: int = fe.SAMPLE_RATE):
    """16-bit PCM mono WAV (used by tests and fixtures)."""
    x = np.clip(np.asarray(samples, dtype=np.float64), -1.0, 1.0)
    pcm = np.round(x * 32767.0).astype("<i2").tobytes()
    buf = io.BytesIO()
    buf.write(b"RIFF" + struct.pack("<I", 36 + len(pcm)) + b"WAVE")
    buf.write(b"fmt " + struct.pack("<IHHIIHH", 16, 1, 1, rate, rate * 2, 2, 16))
    buf.write(b"data" + struct.pack("<I", len(pcm)) + pcm)
    Path(path).write_bytes(buf.getvalue())


def resample(x: np.ndarray, rate_in: int, rate_out: int, half_width: int = 32) -> np.ndarray:
    """Band-limited resampling by a Hann-windowed sinc of ``2·half_width`` taps (cut-off at 0.95 of
    the lower Nyquist rate)."""
    if rate_in == rate_out:
        return x.astype(np.float32)
    x = x.astype(np.float64)
    n_out = int(math.floor(len(x) * rate_out / rate_in))
    ratio = min(1.0, rate_out / rate_in) * 0.95
    out = np.empty(n_out)
    for s in range(0, n_out, 8192):
        t = np.arange(s, min(n_out, s + 8192)) * (rate_in / rate_out)
        base = np.floor(t).astype(np.int64)
        taps = base[:, None] + np.arange(-half_width + 1, half_width + 1)[None, :]
        d = t[:, None] - taps
        w = ratio * np.sinc(ratio * d) * (0.5 + 0.5 * np.cos(np.pi * d / half_width))
        w[np.abs(d) >= half_width] = 0.0
        valid = (taps >= 0) & (taps < len(x))
        out[s : s + len(t)] = (np.where(valid, x[np.clip(taps, 0, len(x) - 1)], 0.0) * w).sum(axis=1)
    return out.astype(np.float32)


def load_audio(path, rate: int = fe.SAMPLE_RATE) -> np.ndarray:
    x, r = read_wav(path)
    return resample(x, r, rate)


# ----------------------------------------------------------------------------------------------
# Corpus index


def _read_names(path: Path) -> list[str]:
    text = path.read_text()
    if path.suffix == ".json":
        return list(json.loads(text))
    return [line.strip() for line in text.splitlines() if line.strip()]


class Corpus:
    """An index of a corpus directory: utterances, splits, styles, templates."""

    def __init__(self, cfg: DataConfig):
        self.cfg = cfg
        self.root = Path(cfg.root)
        if cfg.source_fps is None:
            cfg.source_fps = 60 if cfg.layout == "vocaset" else 30
        if cfg.mouth_close not in ("weight", "seal_fraction"):
            raise ValueError(f"data.mouth_close must be weight or seal_fraction, not {cfg.mouth_close!r}")
        if cfg.source_fps % cfg.fps:
            raise ValueError(f"source fps {cfg.source_fps} is not a multiple of {cfg.fps}")
        if cfg.style_key is None:
            cfg.style_key = "speaker" if cfg.layout == "vocaset" else "style"
        self.utterances = self._index()
        self.by_id = {u.id: u for u in self.utterances}
        if cfg.styles is None:
            cfg.styles = sorted({u.style for u in self.split("train")}) or sorted({u.style for u in self.utterances})
        self.styles = list(cfg.styles)
        self._templates = None
        self._column_order = self._motion_columns()

    def _index(self) -> list[Utterance]:
        manifest = self.root / self.cfg.manifest
        utts = []
        if manifest.exists():
            for line in manifest.read_text().splitlines():
                if not line.strip():
                    continue
                rec = json.loads(line)
                speaker = rec.get("speaker") or "_".join(rec["id"].split("_")[:-1])
                style = str(rec.get(self.cfg.style_key, speaker))
                utts.append(Utterance(rec["id"], speaker, style, rec))
        else:
            for wav in sorted((self.root / self.cfg.wav_dir).glob("*.wav")):
                speaker = "_".join(wav.stem.split("_")[:-1])
                motion = self.motion_path(wav.stem)
                if not motion.exists():
                    continue
                utts.append(Utterance(wav.stem, speaker, speaker, {"id": wav.stem, "speaker": speaker}))
        return utts

    def split(self, name: str) -> list[Utterance]:
        """Utterances of split ``name`` (file, manifest field, or the VOCASET default)."""
        path = self.root / self.cfg.splits_dir / f"{name}.txt"
        if path.exists():
            ids = _read_names(path)
            return [self.by_id[i] for i in ids if i in self.by_id]
        tagged = [u for u in self.utterances if "split" in u.meta]
        if tagged:
            def has(u):
                s = u.meta["split"]
                return name == s if isinstance(s, str) else name in s
            return [u for u in self.utterances if has(u)]
        if self.cfg.layout == "vocaset":
            subjects, lo = {
                "train": (VOCASET_TRAIN, 1), "val": (VOCASET_VAL, 21), "test": (VOCASET_TEST, 21),
            }.get(name, ([], 0))

            def sentence(u):
                digits = "".join(ch for ch in u.id[-2:] if ch.isdigit())
                return int(digits) if digits else 0

            return [u for u in self.utterances if u.speaker in subjects and lo <= sentence(u) <= 40]
        return list(self.utterances) if name == "all" else []

    def style_index(self, style: str, default: int = 0) -> int:
        return self.styles.index(style) if style in self.styles else default

    # -- files ---------------------------------------------------------------------------------

    def wav_path(self, uid):
        return self.root / self.cfg.wav_dir / f"{uid}.wav"

    def motion_path(self, uid):
        sub = self.cfg.motion_dir if self.cfg.motion_space == "arkit52" else self.cfg.vertices_dir
        return self.root / sub / f"{uid}.npy"

    def vertices_path(self, uid):
        return self.root / self.cfg.vertices_dir / f"{uid}.npy"

    def _motion_columns(self):
        if not self.cfg.blendshape_names_file:
            return None
        names = _read_names(self.root / self.cfg.blendshape_names_file)
        order = [None] * len(ARKIT_NAMES)
        for col, name in enumerate(names):
            order[canonical_index(name)] = col
        missing = [ARKIT_NAMES[i] for i, c in enumerate(order) if c is None]
        if missing:
            raise ValueError(f"blendshape columns lack {missing}")
        return order

    @property
    def templates(self) -> dict:
        """speaker → ``[V, 3]`` float32 (``"*"`` for a template shared by all speakers)."""
        if self._templates is None:
            self._templates = self._load_templates()
        return self._templates

    def _load_templates(self):
        names = [self.cfg.template_file] if self.cfg.template_file else [
            "templates.pkl", "template.npy", "templates.npy", "templates.npz", "template.npz", "neutral.npy",
        ]
        for name in names:
            path = self.root / name
            if not path.exists():
                continue
            if path.suffix == ".pkl":
                with open(path, "rb") as f:
                    raw = pickle.load(f, encoding="latin1")
                return {k: np.asarray(v, dtype=np.float32).reshape(-1, 3) for k, v in raw.items()}
            if path.suffix == ".npz":
                with np.load(path) as z:
                    return {k: z[k].astype(np.float32).reshape(-1, 3) for k in z.files}
            return {"*": np.load(path).astype(np.float32).reshape(-1, 3)}
        if self.cfg.motion_space == "vertices":
            raise FileNotFoundError(f"no template among {names} in {self.root}")
        return {}

    def template(self, speaker: str) -> np.ndarray | None:
        t = self.templates
        if speaker in t:
            return t[speaker]
        return t.get("*")

    def load_motion(self, uid, raw: bool = False, frames: slice | None = None) -> np.ndarray:
        """``[T, D]`` float32 in model units at ``fps`` (``raw``: ARKit weights as stored, without
        the seal-fraction encoding). ``frames`` selects frames (at ``fps``) before anything is
        converted: the file is memory-mapped, so only those rows are read, whatever its dtype
        (float16 vertex corpora stay float16 on disk and in the page cache)."""
        m = self._mapped_motion(uid)
        if frames is not None:
            m = m[frames]
        m = np.array(m, dtype=np.float32)  # a copy: the mapped file is read-only
        if self.cfg.motion_space == "arkit52":
            if self._column_order is not None:
                m = m[:, self._column_order]
            if self.cfg.mouth_close == "seal_fraction" and not raw:
                m = encode_seal(m)
        else:
            m = m - self.template(self.by_id[uid].speaker).reshape(1, -1)
        return np.ascontiguousarray(m * self.cfg.motion_scale, dtype=np.float32)

    def first_weights(self, uid) -> np.ndarray:
        """``uid``'s first frame of ARKit weights ``[1, 52]`` in canonical order, as stored, in
        any motion space: in vertex space lead-ins decide from it whether the utterance starts at
        rest (the facetalk layout keeps the weights beside the vertices)."""
        path = self.root / self.cfg.motion_dir / f"{uid}.npy"
        if not path.exists():
            raise ValueError(f"{path}: data.quiet_lead_in needs the utterance's ARKit weights")
        m = np.load(path, mmap_mode="r")
        m = np.array(m.reshape(m.shape[0], -1)[:1], dtype=np.float32)
        return m[:, self._column_order] if self._column_order is not None else m

    def motion_frames(self, uid) -> int:
        """Frames of ``uid``'s motion at ``fps``, read from the file's header."""
        return len(self._mapped_motion(uid))

    def _mapped_motion(self, uid) -> np.ndarray:
        """The stored motion ``[T, D]`` at ``fps``, memory-mapped (nothing read yet), as stored."""
        m = np.load(self.motion_path(uid), mmap_mode="r")
        return m.reshape(m.shape[0], -1)[:: self.cfg.source_fps // self.cfg.fps]

    def load_vertices(self, uid) -> np.ndarray | None:
        """Ground-truth positions ``[T, V, 3]`` at ``fps`` if the corpus has them."""
        path = self.vertices_path(uid)
        if not path.exists():
            return None
        v = np.load(path).astype(np.float32)
        return v.reshape(v.shape[0], -1, 3)[:: self.cfg.source_fps // self.cfg.fps]

    def load_audio(self, uid) -> np.ndarray:
        return load_audio(self.wav_path(uid), self.cfg.sample_rate)

    def data_hash(self, split: str = "train") -> str:
        """sha256 over the split's ids and the bytes of their audio and motion files."""
        h = hashlib.sha256()
        h.update(json.dumps({"layout": self.cfg.layout, "motion_space": self.cfg.motion_space}).encode())
        for u in sorted(self.split(split), key=lambda u: u.id):
            h.update(u.id.encode() + b"\0")
            for path in (self.wav_path(u.id), self.motion_path(u.id)):
                h.update(hashlib.sha256(path.read_bytes()).digest())
        return h.hexdigest()


# ----------------------------------------------------------------------------------------------
# Dataset


def crop_alignment(fps: int, feature_rate: int = fe.FEATURE_RATE) -> int:
    """Motion-frame multiple at which a crop starts on a mel frame (3 at 30 fps)."""
    return fps // math.gcd(fps, feature_rate)


class MotionDataset(torch.utils.data.Dataset):
    """Items of one split: ``motion [T, D]``, ``mel [M, n_mels]`` (normalised log-mel of the whole
    utterance), optionally ``audio [N]``, ``style`` index. Cropped when ``crop_frames`` is set
    and ``train`` is true (deterministic in ``seed``, epoch and index).

    Features and ARKit motion are cached in memory after the first read. Vertex motion is not:
    at V·3 values a frame it would not fit (3 h of the default head is 19 GB in float32), so each
    item reads just its frames from the memory-mapped file (``Corpus.load_motion(frames=…)``),
    and the processes of a DDP run share the page cache."""

    def __init__(self, corpus: Corpus, split: str, train: bool = False, seed: int = 0, default_style: int = 0):
        self.corpus, self.cfg = corpus, corpus.cfg
        self.utterances = corpus.split(split)
        self.train, self.seed, self.epoch = train, seed, 0
        self.frontend = fe.FrontEndConfig(**self.cfg.frontend)
        self.default_style = default_style
        self.mapped_motion = self.cfg.motion_space == "vertices"
        self._cache = {}
        self._features_key = None

    def __len__(self):
        return len(self.utterances)

    def set_epoch(self, epoch: int):
        self.epoch = epoch

    def load(self, i: int) -> dict:
        if i not in self._cache:
            u = self.utterances[i]
            item = {"id": u.id, "style": self.corpus.style_index(u.style, self.default_style)}
            if self.mapped_motion:
                item["frames"] = self.corpus.motion_frames(u.id)
            else:
                item["motion"] = torch.from_numpy(self.corpus.load_motion(u.id))
            lead = None
            if self.train and self.cfg.quiet_lead_in:
                weights = self.corpus.first_weights(u.id) if self.mapped_motion else item["motion"].numpy()
                lead = lead_in(u.id, self.cfg.quiet_lead_in, weights, ARKIT_NAMES, self.cfg.fps,
                               self.cfg.sample_rate)
            if lead is not None and self.mapped_motion:  # the first frame is repeated as it is read
                item["frames"] += lead[1]
                item["lead_frames"] = lead[1]
            elif lead is not None:
                item["motion"] = torch.cat([item["motion"][:1].expand(lead[1], -1), item["motion"]])
            if self.cfg.needs_mel or self.cfg.needs_audio:
                audio = self.corpus.load_audio(u.id)
                key = u.id
                if lead is not None:
                    audio, key = np.concatenate([lead[0], audio]), f"{u.id}-lead{lead[1]}"
                if self.cfg.needs_mel:
                    # The Whisper front end's positions cycle every 30 s: training utterances
                    # are encoded at a phase of their own, so the adapter sees every position.
                    phase = whisper.utterance_phase(u.id) if self.train and self.frontend.type == "whisper" else 0
                    item["mel"] = self.features(key, audio, phase)
                if self.cfg.needs_audio:
                    item["audio"] = torch.from_numpy(audio)
            self._cache[i] = item
        return self._cache[i]

    def features(self, uid: str, audio: np.ndarray, phase: int) -> torch.Tensor:
        """The front end's features of one utterance. The Whisper front end's are also kept on
        disk (``<root>/cache/whisper-<config hash>/<uid>-<phase>.npy``, float32, written
        atomically), since they cost more to compute than the rest of an epoch."""
        if self.frontend.type != "whisper":
            return fe.features(torch.from_numpy(audio), self.frontend)
        if self._features_key is None:  # the configuration and the weights' bytes
            h = hashlib.sha256(json.dumps(self.frontend.to_dict(), sort_keys=True).encode())
            h.update(Path(self.frontend.whisper.get("weights", "").partition("#")[0]).read_bytes())
            self._features_key = h.hexdigest()[:16]
        path = self.corpus.root / "cache" / f"whisper-{self._features_key}" / f"{uid}-{phase}.npy"
        if path.exists():
            return torch.from_numpy(np.load(path))
        x = fe.features(torch.from_numpy(audio), self.frontend, phase)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, x.numpy())
        os.replace(tmp, path)
        return x

    def __getitem__(self, i: int) -> dict:
        item = dict(self.load(i))
        item["mel_offset"] = 0
        t = item.pop("frames") if self.mapped_motion else item["motion"].shape[0]
        start, length = 0, t
        crop = self.cfg.crop_frames
        if self.train and crop:
            # Every training item goes through `crop` (utterances shorter than the crop whole, from
            # frame 0), so that all items of a batch carry the same mel context offset.
            if t > crop:
                align = crop_alignment(self.cfg.fps, self.frontend.feature_rate)
                g = torch.Generator().manual_seed(((self.seed * 1_000_003 + self.epoch) * 1_000_003 + i) % (2**31))
                start = int(torch.randint(0, (t - crop) // align + 1, (1,), generator=g)) * align
            length = min(crop, t)
            item = self.crop(item, start, length)
        if self.mapped_motion:
            lead = item.pop("lead_frames", 0)  # frames of the lead-in: copies of stored frame 0
            repeats = min(max(lead - start, 0), length)  # the crop's frames within the lead-in
            first = max(start - lead, 0)
            frames = slice(first, first + max(length - repeats, 1 if repeats else 0))
            motion = self.corpus.load_motion(item["id"], frames=frames)
            if repeats:
                motion = np.concatenate([np.repeat(motion[:1], repeats, 0), motion[: length - repeats]])
            item["motion"] = torch.from_numpy(np.ascontiguousarray(motion))
        if self.cfg.closure_weight or self.cfg.open_weight:
            item["frame_weight"] = frame_weights(item["motion"], self.cfg)
        return item

    def crop(self, item: dict, start: int, length: int) -> dict:
        fps, rate = self.cfg.fps, self.frontend.feature_rate
        out = dict(item)
        if "motion" in item:
            out["motion"] = item["motion"][start : start + length]
        if "mel" in item:
            ctx = self.cfg.mel_context
            m0 = start * rate // fps
            m1 = (start + length) * rate // fps + ctx
            mel = torch.nn.functional.pad(item["mel"], (0, 0, ctx, 0))
            out["mel"] = mel[m0 : m0 + ctx + (m1 - m0)]
            out["mel_offset"] = ctx
        if "audio" in item:
            sr = self.cfg.sample_rate
            out["audio"] = item["audio"][start * sr // fps : (start + length) * sr // fps]
        return out


def frame_weights(motion: torch.Tensor, cfg: DataConfig) -> torch.Tensor:
    """``[T]`` loss weights ``1 + closure_weight·seal + open_weight·jawOpen`` (seal: the seal
    fraction of ``encode_seal``, the mouthClose column of an ``arkit52``/``seal_fraction`` corpus's
    motion; both columns clamped to 0–1)."""
    if cfg.motion_space != "arkit52" or cfg.mouth_close != "seal_fraction":
        raise ValueError("data.closure_weight and data.open_weight need motion_space arkit52 and "
                         "mouth_close seal_fraction")
    from .arkit import JAW_OPEN, MOUTH_CLOSE
    return (1.0 + cfg.closure_weight * motion[:, MOUTH_CLOSE].clamp(0.0, 1.0)
            + cfg.open_weight * motion[:, JAW_OPEN].clamp(0.0, 1.0))


def collate(items: list[dict]) -> dict:
    """Pads a list of items into a batch (zeros past each item's end)."""
    b = len(items)
    lengths = torch.tensor([it["motion"].shape[0] for it in items])
    t, d = int(lengths.max()), items[0]["motion"].shape[1]
    batch = {
        "ids": [it["id"] for it in items],
        "lengths": lengths,
        "style": torch.tensor([it["style"] for it in items]),
        "motion": torch.zeros(b, t, d),
    }
    for j, it in enumerate(items):
        batch["motion"][j, : lengths[j]] = it["motion"]
    if "frame_weight" in items[0]:
        batch["frame_weight"] = torch.zeros(b, t)
        for j, it in enumerate(items):
            batch["frame_weight"][j, : lengths[j]] = it["frame_weight"]
    offsets = {it.get("mel_offset", 0) for it in items}
    assert len(offsets) == 1, "items of one batch must share the mel offset"
    batch["mel_offset"] = offsets.pop()
    for key in ("mel", "audio"):
        if key in items[0]:
            lens = torch.tensor([it[key].shape[0] for it in items])
            shape = (b, int(lens.max())) + tuple(items[0][key].shape[1:])
            x = torch.zeros(shape)
            for j, it in enumerate(items):
                x[j, : lens[j]] = it[key]
            batch[key], batch[f"{key}_lengths"] = x, lens
    return batch
