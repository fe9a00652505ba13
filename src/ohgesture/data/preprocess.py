"""Preprocessing: a corpus becomes a feature cache, one file per take plus an index.

Cache layout::

    CACHE/
      index.json              takes, splits, fps, representation, feature settings, labels, skipped takes
      skeleton.bvh            rest pose of the joints the features describe (the model's output skeleton)
      full_skeleton.bvh       the corpus's whole skeleton, to write outputs back on
      normalizer.safetensors  mean / std of motion and audio features, from the train split only
      takes/NAME.safetensors  motion (T, J, C), acoustic (T, Da), speech (T, Ds), text (T, Dt), semantic (T,)

Every take file is written atomically and carries the fingerprint of the settings that made it and the
content hash of its input files (motion, audio, transcript, semantic scores), so a re-run skips finished
takes, redoes a take whose files changed, and an interrupted run resumes. A take that fails (corrupt
file, missing audio, motion and audio of clearly different lengths) is listed in ``index.json`` under
``skipped`` with the reason, never silently lost. A cache made with other settings is not rebuilt in
place unless asked (``force``): runs trained on it could no longer resume.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import safe_open

from ohgesture.atomic import atomic_save_arrays, atomic_write_text
from ohgesture.checkpoint import rest_pose
from ohgesture.data.compatibility import CACHE_VERSION, setting_changes
from ohgesture.data.datasets import Corpus, Take, discover, load_motion
from ohgesture.data.normalize import compute_statistics, save_statistics
from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.features.audio import (
    SAMPLE_RATE,
    AcousticSettings,
    acoustic_features,
    load_audio,
    motion_frame_count,
)
from ohgesture.features.text import read_transcript, text_features
from ohgesture.motion import Representation, encode, mirror_motion, resample, subset_motion, write_bvh
from ohgesture.motion.mirror import mirror_pairs

INDEX = "index.json"
TAKES = "takes"
DEFAULT_FPS = {"beat": 15.0, "zeggs": 20.0, "beat2": 15.0, "bandai": 15.0, "folder": 20.0}
MIRROR_SUFFIX = "~mirror"
MAX_LENGTH_MISMATCH_S = 3.0
"""Motion and audio of one take may differ by this much (recordings stop at slightly different times);
more means the files do not belong together."""


@dataclass(frozen=True)
class PreprocessSettings:
    """What a cache holds. ``speech_encoder`` None turns learned speech features off; ``text`` False
    turns text features off; ``mirror`` adds a left/right mirrored copy of every train take (ZEGGS)."""

    fps: float = 20.0
    representation: Representation = field(default_factory=Representation)
    acoustic: bool = True
    speech_encoder: str | None = "whisper"
    speech_encoder_path: str | None = None
    speech_encoder_layer: int | None = None
    text: bool = True
    mirror: bool = False

    def to_dict(self) -> dict[str, Any]:
        values = asdict(self)
        values["representation"] = self.representation.to_dict()
        return values

    def fingerprint(self) -> str:
        text = json.dumps({"version": CACHE_VERSION, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TakeResult:
    """A finished take (``file`` set) or a skipped one (``reason`` set)."""

    take: Take
    name: str
    file: str | None = None
    frames: int = 0
    reason: str | None = None


def preprocess(dataset: str, root: str | Path, out: str | Path, settings: PreprocessSettings,
               workers: int = 1, progress: Callable[[int, int], None] | None = None, force: bool = False,
               **options) -> dict[str, Any]:
    """Build (or complete) the cache of ``dataset`` at ``root`` in ``out``; return the index.

    An existing cache made from another dataset or with other settings is refused unless ``force``.
    """
    out = Path(out)
    if not force:
        _refuse_other_settings(out, dataset, settings)
    corpus = discover(dataset, root, **options)
    (out / TAKES).mkdir(parents=True, exist_ok=True)
    jobs = _jobs(corpus, settings)
    if not jobs:
        raise OhgestureError(f"{corpus.root}: no takes found for dataset {dataset!r}")
    results = _run(jobs, corpus, settings, out, workers, progress)
    index = _index(corpus, settings, results, out)
    _write_skeletons(corpus, results, settings, out)
    train_files = [out / r.file for r in results if r.file and r.take.split == "train"]
    if not train_files:
        raise OhgestureError(f"{out}: no take of the train split could be preprocessed")
    save_statistics(compute_statistics(train_files), out)
    atomic_write_text(out / INDEX, json.dumps(index, indent=1))
    return index


def _refuse_other_settings(out: Path, dataset: str, settings: PreprocessSettings) -> None:
    """Raise when ``out`` holds a cache whose dataset or settings differ, naming each difference."""
    if not (out / INDEX).is_file():
        return
    try:
        index = json.loads((out / INDEX).read_text(encoding="utf-8"))
        before = {"dataset": index["dataset"], **index["settings"]}
    except (OSError, ValueError, KeyError, TypeError):
        raise InputFileError(out / INDEX, "is not a readable cache index (use --force to rebuild the cache)"
                             ) from None
    changed = setting_changes(before, {"dataset": dataset, **settings.to_dict()})
    if changed:
        raise InputFileError(out, f"holds a cache made with other settings ({', '.join(changed)}); "
                                  "use --force to rebuild it (runs trained on it cannot resume then)")


def _jobs(corpus: Corpus, settings: PreprocessSettings) -> list[tuple[Take, bool]]:
    """(take, mirrored) pairs: every take, plus mirrored train takes when asked and sensible."""
    jobs = [(take, False) for take in corpus.takes]
    if settings.mirror and corpus.mirror_pairs:
        jobs += [(take, True) for take in corpus.takes if take.split == "train"]
    return jobs


def _run(jobs: list[tuple[Take, bool]], corpus: Corpus, settings: PreprocessSettings, out: Path,
         workers: int, progress: Callable[[int, int], None] | None) -> list[TakeResult]:
    results: list[TakeResult] = []

    def done(result: TakeResult) -> None:
        results.append(result)
        if progress is not None:
            progress(len(results), len(jobs))

    if workers <= 1:
        for take, mirrored in jobs:
            done(process_take(take, mirrored, corpus.joints, settings, out))
    else:
        context = multiprocessing.get_context("spawn")  # torch and CTranslate2 do not survive fork
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            futures = [pool.submit(process_take, take, mirrored, corpus.joints, settings, out)
                       for take, mirrored in jobs]
            for future in as_completed(futures):
                done(future.result())
    order = {(take.name, mirrored): i for i, (take, mirrored) in enumerate(jobs)}
    return sorted(results, key=lambda r: order[(r.take.name, r.name.endswith(MIRROR_SUFFIX))])


def process_take(take: Take, mirrored: bool, joints: tuple[str, ...] | None, settings: PreprocessSettings,
                 out: Path) -> TakeResult:
    """Compute and write one take's features, or report why it cannot be used. Never raises for a
    bad take: whatever a corrupt file makes a reader raise becomes the skip reason."""
    name = take.name + (MIRROR_SUFFIX if mirrored else "")
    relative = f"{TAKES}/{name}.safetensors"
    path = out / relative
    try:
        fingerprint = take_fingerprint(take, settings)
        finished = _finished_frames(path, fingerprint)
        if finished is not None:
            return TakeResult(take, name, relative, finished)
        arrays = take_features(take, mirrored, joints, settings)
    except Exception as error:  # any failure of a take's files skips that take, with the reason
        return TakeResult(take, name, reason=f"{type(error).__name__}: {error}")
    atomic_save_arrays(path, arrays, metadata={"fingerprint": fingerprint, "take": take.name})
    return TakeResult(take, name, relative, int(arrays["motion"].shape[0]))


def take_fingerprint(take: Take, settings: PreprocessSettings) -> str:
    """The settings' fingerprint and the SHA-256 of every input file's bytes: any change redoes the take."""
    digest = hashlib.sha256(settings.fingerprint().encode())
    for source in (take.motion, take.audio, take.transcript, take.semantic):
        digest.update(b"\0" if source is None else _file_digest(source))
    return digest.hexdigest()[:32]


def _file_digest(path: Path) -> bytes:
    with path.open("rb") as file:
        return hashlib.file_digest(file, "sha256").digest()


def _finished_frames(path: Path, fingerprint: str) -> int | None:
    """Frame count of a take file made with the same settings, or None when it must be (re)made."""
    if not path.exists():
        return None
    try:
        with safe_open(path, framework="numpy") as file:
            if (file.metadata() or {}).get("fingerprint") != fingerprint:
                return None
            return int(file.get_slice("motion").get_shape()[0])
    except Exception:  # a damaged file is simply made again
        return None


def take_features(take: Take, mirrored: bool, joints: tuple[str, ...] | None,
                  settings: PreprocessSettings) -> dict[str, np.ndarray]:
    """All arrays of one take, trimmed to the common length of its motion and audio."""
    motion = load_motion(take).in_file_order()  # features list joints as skeleton.bvh does
    if joints is not None:
        motion = subset_motion(motion, joints)
    motion = resample(motion, settings.fps)
    if mirrored:
        motion = mirror_motion(motion)
    audio = load_audio(take.audio) if take.audio is not None else None
    frames = motion.num_frames
    if audio is not None:
        _check_lengths(take, motion.duration, len(audio) / SAMPLE_RATE)
        frames = min(frames, motion_frame_count(len(audio), settings.fps))
    if frames < 1:
        raise OhgestureError(f"{take.motion}: no frames left after aligning motion and audio")
    arrays = {"motion": encode(motion.slice(0, frames), settings.representation)}
    if audio is not None:
        arrays.update(_speech_arrays(audio, frames, settings))
        if settings.text:
            words = read_transcript(take.transcript, audio) if take.transcript is not None else []
            arrays["text"] = text_features(words, settings.fps, frames)
    arrays["semantic"] = semantic_scores(take.semantic, settings.fps, frames)
    return {name: np.ascontiguousarray(value, dtype=np.float32) for name, value in arrays.items()}


def _check_lengths(take: Take, motion_seconds: float, audio_seconds: float) -> None:
    if abs(motion_seconds - audio_seconds) > MAX_LENGTH_MISMATCH_S:
        raise OhgestureError(f"{take.motion}: the motion lasts {motion_seconds:.1f} s but {take.audio} "
                             f"{audio_seconds:.1f} s: they do not seem to be one recording")


def _speech_arrays(audio: np.ndarray, frames: int, settings: PreprocessSettings) -> dict[str, np.ndarray]:
    from ohgesture.features.incremental import speech_features
    from ohgesture.features.speech_encoder import make_speech_encoder

    arrays = {}
    if settings.acoustic:
        arrays["acoustic"] = acoustic_features(audio, settings.fps, frames)
    if settings.speech_encoder is not None:
        encoder = make_speech_encoder(settings.speech_encoder, settings.speech_encoder_path,
                                      settings.speech_encoder_layer)
        arrays["speech"] = speech_features(encoder, audio, settings.fps, frames)  # the stream's windows
    return arrays


def semantic_scores(path: Path | None, fps: float, frames: int) -> np.ndarray:
    """Per-frame semantic relevance from a BEAT semantic ``.txt`` (the highest score of the spans
    covering the frame; 0 elsewhere and when there is no file). Rows: type start end duration score ..."""
    scores = np.zeros(frames, dtype=np.float32)
    if path is None:
        return scores
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        fields = line.split("\t")
        try:
            start, end, score = float(fields[1]), float(fields[2]), float(fields[4])
        except (IndexError, ValueError):
            continue
        first, last = int(np.ceil(start * fps)), int(np.floor(end * fps))
        scores[max(first, 0):min(last + 1, frames)] = np.maximum(scores[max(first, 0):min(last + 1, frames)],
                                                                  score)
    return scores


def _index(corpus: Corpus, settings: PreprocessSettings, results: list[TakeResult],
           out: Path) -> dict[str, Any]:
    done = [r for r in results if r.file]
    speakers = sorted({r.take.speaker for r in done if r.take.speaker is not None})
    skipped = [{"name": name, "reason": reason} for name, reason in corpus.skipped.items()]
    skipped += [{"name": r.name, "reason": r.reason} for r in results if r.reason]
    return {
        "version": CACHE_VERSION,
        "dataset": corpus.name,
        "root": str(corpus.root),
        "fps": settings.fps,
        "settings": settings.to_dict(),
        "fingerprint": settings.fingerprint(),
        "representation": settings.representation.to_dict(),
        "features": _feature_shapes(out / done[0].file) if done else {},
        "acoustic_settings": AcousticSettings().as_dict() if settings.acoustic else None,
        "labels": {"title": corpus.labels.title, "names": list(corpus.labels.names)},
        "speakers": speakers,
        "joints": list(corpus.joints) if corpus.joints else None,
        "takes": [{"name": r.name, "file": r.file, "frames": r.frames, "split": r.take.split,
                   "emotion": r.take.emotion, "speaker": r.take.speaker,
                   "audio": None if r.take.audio is None else str(r.take.audio),
                   "mirrored": r.name.endswith(MIRROR_SUFFIX)} for r in done],
        "skipped": skipped,
    }


def _feature_shapes(path: Path) -> dict[str, list[int]]:
    """Shapes without the frame axis of the arrays a take file holds, e.g. ``{"motion": [J, C]}``."""
    with safe_open(path, framework="numpy") as file:
        return {name: list(file.get_slice(name).get_shape()[1:]) for name in file.keys()}  # noqa: SIM118


def _write_skeletons(corpus: Corpus, results: list[TakeResult], settings: PreprocessSettings,
                     out: Path) -> None:
    """The model's output skeleton and the corpus's full skeleton, from the first finished take."""
    first = next((r for r in results if r.file), None)
    if first is None:
        return
    full = load_motion(first.take).in_file_order()
    model = subset_motion(full, corpus.joints) if corpus.joints is not None else full
    write_bvh(rest_pose(model.skeleton, settings.fps), out / "skeleton.bvh")
    write_bvh(rest_pose(full.skeleton, settings.fps), out / "full_skeleton.bvh")
    if settings.mirror and corpus.mirror_pairs and not mirror_pairs(model.skeleton):
        raise OhgestureError(f"{corpus.root}: mirroring asked for, but no left/right joint pairs found")


def with_fps(settings: PreprocessSettings, dataset: str, fps: float | None) -> PreprocessSettings:
    """``settings`` at ``fps``, or at the dataset's usual rate (BEAT 15, ZEGGS 20, ...) when None."""
    return replace(settings, fps=fps if fps is not None else DEFAULT_FPS[dataset])
