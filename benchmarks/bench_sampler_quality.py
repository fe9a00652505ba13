"""Sample quality per sampler setting: a trained tiny model's samples against DDIM 50's.

Two trained tiny OHGesture models (the learning tests' settings): one on the synthetic corpus (20
takes, 12 trained on; samples for the 8 unseen takes' speech), one on the real ZEGGS pair (400 steps;
samples for its own speech). Each setting samples every consecutive clip of that speech in one batch,
for several seeds, from the same initial noise per seed (DDIM and DPM-Solver++ are both deterministic
given the noise), and is scored by:

- FGD raw: the Frechet distance of per-frame features, generated vs real;
- FGD encoded: the Frechet distance in the latent space of an FGD encoder trained on the same cache;
- timing: on the synthetic corpus, BeatAlign (sigma 0.1 s) against the stressed-syllable onsets the
  corpus was built from, as tests/test_learning.py scores it; on ZEGGS, the correlation between mean
  joint speed and the audio's onset strength.

The FGDs are computed on the samples of all seeds pooled, the timing is the mean over the seeds; "vs
DDIM 50" is the relative change from DDIM 50 with linear spacing, and the "DDIM 50, other seeds" row
gives the seed-to-seed noise the changes should be read against. The whole-take table adds, for each
FGD change, a 90 % interval from a paired bootstrap over the seeds (``metrics.bootstrap``): every
setting starts from the same noise per seed, so their changes are far surer than that noise alone
suggests.
"""

from __future__ import annotations

import argparse
import itertools
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from common import data_dir, machine_line

from ohgesture.conditioning import Conditioning
from ohgesture.config import load_config
from ohgesture.data.normalize import denormalize, normalize
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import synthesize_take, write_corpus
from ohgesture.data.windows import Cache, WindowDataset, WindowSettings, motion_windows
from ohgesture.diffusion import kept_steps
from ohgesture.features.audio import load_audio
from ohgesture.metrics import (
    beat_align,
    change_interval,
    fgd,
    frechet_distance,
    load_motion_encoder,
    motion_beats,
    raw_fgd,
    resampled_distances,
    speed_onset_correlation,
    train_motion_encoder,
    windows_of,
)
from ohgesture.motion import decode, encode, subset_motion
from ohgesture.pipeline import GesturePipeline
from ohgesture.sampling import sample_clip
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
ACOUSTIC_ONLY = PreprocessSettings(fps=15.0, speech_encoder=None, text=False)
TAKES, SECONDS, CORPUS_SEED = 20, 20.0, 0
FGD_WINDOW = 32
SIGMA = 0.1
SAMPLE_RATE = 16000
BOOTSTRAP_RESAMPLES = 1000


@dataclass
class Speech:
    """Consecutive clips of held-out speech: a collated batch, where each clip comes from, and what
    its timing is scored against."""

    batch: dict[str, torch.Tensor]
    take: np.ndarray  # (W,) index of the clip's take
    start: np.ndarray  # (W,) first frame of the clip
    onsets: list[np.ndarray] | None  # per take: stroke onsets (s), synthetic corpus only
    audio: list[np.ndarray] | None  # per take: 16 kHz speech, ZEGGS only


def clips(cache: Cache, splits: tuple[str, ...], frames: int, seed_frames: int) -> tuple[dict, np.ndarray,
                                                                                         np.ndarray, list]:
    settings = WindowSettings(clip_frames=frames, stride=frames, seed_frames=seed_frames,
                              audio_features=["acoustic"])
    parts = [WindowDataset(cache, split, settings) for split in splits]
    items = [part[i] for part in parts for i in range(len(part))]
    batch = {key: torch.stack([item[key] for item in items]) for key in items[0]}
    offsets = np.cumsum([0] + [len(part.takes) for part in parts])[:-1]
    take = np.concatenate([part.windows[:, 0] + offset for part, offset in zip(parts, offsets, strict=True)])
    start = np.concatenate([part.windows[:, 1] for part in parts])
    return batch, take, start, [t for part in parts for t in part.takes]


def train_tiny(cache: Path, out: Path, *overrides: str) -> GesturePipeline:
    if not (out / "checkpoint" / "config.json").exists():
        config = load_config(TrainConfig, CONFIGS / "ohgesture_tiny.yaml", list(overrides))
        Trainer(config, cache, out).fit()
    return GesturePipeline.from_pretrained(out / "checkpoint")


def fgd_encoder(cache: Path, out: Path, steps: int) -> Path:
    if not (out / "config.json").exists():
        windows, _ = motion_windows(cache, "train", FGD_WINDOW, 4)
        train_motion_encoder(windows, out, steps=steps, batch_size=64, progress=False)
    return out


def synthetic_setup(folder: Path, fgd_steps: int) -> tuple[GesturePipeline, Cache, Speech, Path]:
    corpus, cache_dir = folder / "corpus", folder / "cache"
    if not cache_dir.exists():
        write_corpus(corpus, takes=TAKES, seconds=SECONDS, seed=CORPUS_SEED)
        preprocess("folder", corpus, cache_dir, ACOUSTIC_ONLY)
    cache = Cache(cache_dir)
    pipe = train_tiny(cache_dir, folder / "run")
    batch, take, start, takes = clips(cache, ("val", "test"), pipe.clip_frames, pipe.seed_frames)
    names = [path.stem for path in sorted(corpus.glob("*.bvh"))]
    onsets = [synthesize_take(names.index(t["name"]), seconds=SECONDS, seed=CORPUS_SEED).stroke_onsets
              for t in takes]
    encoder = fgd_encoder(cache_dir, folder / "fgd", fgd_steps)
    return pipe, cache, Speech(batch, take, start, onsets, None), encoder


def zeggs_setup(folder: Path, fgd_steps: int) -> tuple[GesturePipeline, Cache, Speech, Path]:
    root, cache_dir = folder / "zeggs", folder / "cache"
    if not cache_dir.exists():
        root.mkdir(parents=True)
        take = data_dir() / "zeggs" / "067_Speech_2_x_1_0"
        os.symlink(f"{take}_30fps.bvh", root / "067_Speech_2.bvh")
        os.symlink(f"{take}.wav", root / "067_Speech_2.wav")
        preprocess("folder", root, cache_dir, ACOUSTIC_ONLY)
    cache = Cache(cache_dir)
    pipe = train_tiny(cache_dir, folder / "run", "train.steps=400", "data.stride=40")
    batch, take, start, takes = clips(cache, ("train",), pipe.clip_frames, pipe.seed_frames)
    audio = [load_audio(t["audio"]) for t in takes]
    encoder = fgd_encoder(cache_dir, folder / "fgd", fgd_steps)
    return pipe, cache, Speech(batch, take, start, None, audio), encoder


def clip_condition(speech: Speech) -> Conditioning:
    """The clips' condition: their speech, emotion and seed gesture, the null speaker."""
    batch = speech.batch
    return Conditioning(audio=batch["audio"], emotion=batch["emotion"],
                        speaker=torch.zeros_like(batch["speaker"]), seed=batch["seed"],
                        seed_mask=batch["has_seed"])


def generate(pipe: GesturePipeline, speech: Speech, sampler: str, steps: int, seed: int,
             spacing: str = "linear") -> np.ndarray:
    """Raw motion features (W, N, J, C) of every clip. Without inpainting the deterministic samplers
    draw only the initial noise from the generator: one seed, the same noise for every setting."""
    normalised = sample_clip(pipe.model, clip_condition(speech), speech.batch["audio"].shape[1],
                             pipe.schedule, sampler=sampler, steps=steps, spacing=spacing,
                             generator=torch.Generator().manual_seed(seed))
    return denormalize(normalised.numpy(), pipe.statistics, "motion")


def positions(pipe: GesturePipeline, features: np.ndarray) -> list[np.ndarray]:
    return [decode(clip, pipe.skeleton, pipe.fps, pipe.representation).global_positions()
            for clip in features]


def timing(pipe: GesturePipeline, speech: Speech, clip_positions: list[np.ndarray]) -> float:
    takes = int(speech.take.max()) + 1
    if speech.onsets is not None:  # BeatAlign of each take's clips against its own onsets
        beats = [[] for _ in range(takes)]
        for clip, take, start in zip(clip_positions, speech.take, speech.start, strict=True):
            beats[take].extend(motion_beats(clip, pipe.fps) + start / pipe.fps)
        return float(np.mean([beat_align(speech.onsets[k], np.array(beats[k]), SIGMA) for k in range(takes)]))
    scores = []
    for k in range(takes):  # clips of a take in order make its whole motion
        order = np.flatnonzero(speech.take == k)[np.argsort(speech.start[speech.take == k])]
        motion = np.concatenate([clip_positions[i] for i in order])
        scores.append(speed_onset_correlation(motion, pipe.fps, speech.audio[k], SAMPLE_RATE))
    return float(np.mean(scores))


def scores(pipe: GesturePipeline, speech: Speech, encoder, generated: list[np.ndarray]) -> dict[str, float]:
    """FGD of the seeds' samples pooled (one Frechet distance over all of them, whose estimate is less
    noisy than a mean of per-seed distances), and the mean timing over the seeds."""
    real = denormalize(speech.batch["motion"].numpy(), pipe.statistics, "motion")  # (W, N, J, C)
    flat = lambda x: x.reshape(*x.shape[:2], -1)  # noqa: E731
    cut = lambda x: np.concatenate([windows_of(clip, FGD_WINDOW, 8) for clip in flat(x)])  # noqa: E731
    pooled = np.concatenate(generated)  # (S * W, N, J, C)
    return {"fgd_raw": raw_fgd(flat(real), flat(pooled)),
            "fgd": fgd(cut(real), cut(pooled), encoder),
            "timing": float(np.mean([timing(pipe, speech, positions(pipe, g)) for g in generated]))}


def measure(pipe, speech, encoder, sampler: str, steps: int, seeds: list[int], spacing: str = "linear"
            ) -> tuple[dict, float]:
    generated, seconds = [], 0.0
    for seed in seeds:
        start = time.perf_counter()
        generated.append(generate(pipe, speech, sampler, steps, seed, spacing))
        seconds += time.perf_counter() - start
    return scores(pipe, speech, encoder, generated), seconds / len(seeds)


def x0_path(pipe: GesturePipeline, speech: Speech, steps: int = 200) -> None:
    """Where along a fine DDIM chain (linear spacing) the model's x0 estimate moves: the timestep by
    which it has covered each share of its whole path (the sum of its RMS changes from step to step),
    and the 25 steps that would split that path evenly, beside sqrt's and linear's."""
    estimates = []
    sample_clip(pipe.model, clip_condition(speech), speech.batch["audio"].shape[1], pipe.schedule,
                steps=steps, spacing="linear", generator=torch.Generator().manual_seed(0),
                callback=lambda i, n, x_t, x0: estimates.append(x0.clone()))
    visited = kept_steps(pipe.schedule.num_steps, steps, "linear").flip(0).numpy()  # noisiest first
    moves = [float((b - a).pow(2).mean().sqrt()) for a, b in itertools.pairwise(estimates)]
    covered = np.concatenate([[0.0], np.cumsum(moves)]) / np.sum(moves)
    at = lambda share: int(visited[np.searchsorted(covered, share)])  # noqa: E731
    print(f"\nx0 estimate along DDIM {steps} (linear): "
          + ", ".join(f"{share:.0%} of its path by t = {at(share)}" for share in (0.1, 0.25, 0.5, 0.75, 0.9)))
    print("25 steps splitting it evenly:", [at(share) for share in np.linspace(0, 1, 25)])
    for spacing in ("sqrt", "linear"):
        print(f"{spacing} 25:", kept_steps(pipe.schedule.num_steps, 25, spacing).flip(0).tolist())


def take_inputs(pipe: GesturePipeline, cache: Cache, takes: list[dict]) -> list[tuple[np.ndarray, None]]:
    """Each take's normalised audio features (T, Da), as generation reads them."""
    return [(normalize(cache.read(t, "acoustic", 0, t["frames"]), pipe.statistics, "acoustic"), None)
            for t in takes]


def whole_takes(pipe: GesturePipeline, inputs, schedule: str, sampler: str, steps: int, seed: int,
                spacing: str = "linear", precision: str = "float32") -> list[np.ndarray]:
    """Raw motion features (T, J, C) of every take, generated whole through the pipeline's ``schedule``."""
    controls = [{"sampler": sampler, "steps": steps, "spacing": spacing, "seed": seed + i,
                 "precision": precision} for i in range(len(inputs))]
    motions = pipe.generate_batch(inputs, controls, schedule=schedule)
    return [encode(subset_motion(m, pipe.skeleton.names), pipe.representation) for m in motions]


def fgd_rows(takes: list[np.ndarray], encoder) -> dict[str, np.ndarray]:
    """Whole takes (T, J, C) as the two FGDs see them: their frames (F, D) and the embeddings of their
    windows (W, latent)."""
    frames = [x.reshape(len(x), -1) for x in takes]
    windows = np.concatenate([windows_of(x, FGD_WINDOW, 8) for x in frames])
    return {"fgd_raw": np.concatenate(frames), "fgd": encoder.embed(windows)}


def take_scores(pipe: GesturePipeline, real: dict[str, np.ndarray], speech: Speech, encoder,
                generated: list[list[np.ndarray]]) -> tuple[dict[str, float], dict[str, list[np.ndarray]]]:
    """FGD raw and encoded of the seeds' whole takes pooled against the real takes' rows (``fgd_rows``),
    and the mean timing: BeatAlign of each take against its stroke onsets (synthetic) or speed-onset
    correlation (ZEGGS). Also each seed's rows, for the bootstrap."""
    units = {key: [] for key in real}
    for seed in generated:
        for key, rows in fgd_rows(seed, encoder).items():
            units[key].append(rows)
    timings = []
    for seed in generated:
        moved = [decode(x, pipe.skeleton, pipe.fps, pipe.representation).global_positions() for x in seed]
        if speech.onsets is not None:
            timings.append(np.mean([beat_align(onsets, motion_beats(p, pipe.fps), SIGMA)
                                    for onsets, p in zip(speech.onsets, moved, strict=True)]))
        else:
            timings.append(np.mean([speed_onset_correlation(p, pipe.fps, a, SAMPLE_RATE)
                                    for p, a in zip(moved, speech.audio, strict=True)]))
    result = {key: frechet_distance(real[key], np.concatenate(units[key])) for key in real}
    return {**result, "timing": float(np.mean(timings))}, units


def schedule_table(pipe: GesturePipeline, cache: Cache, splits: tuple[str, ...], speech: Speech, encoder,
                   settings: list[str], seeds: list[int]) -> None:
    """Whole takes through ``generate``'s schedules against sequential DDIM 50 with linear spacing (the
    defaults before the speed work; ``settings``: schedule:sampler:steps[:spacing[:precision]], e.g.
    parallel:ddim:25:auto:auto, generate's defaults), with a paired bootstrap interval of each FGD
    change."""
    takes = [t for split in splits for t in cache.takes(split)]
    inputs = take_inputs(pipe, cache, takes)
    real = fgd_rows([cache.read(t, "motion", 0, t["frames"]) for t in takes], encoder)

    def run(schedule: str, sampler: str, steps: int, chosen: list[int], spacing: str = "linear",
            precision: str = "float32"):
        start = time.perf_counter()
        generated = [whole_takes(pipe, inputs, schedule, sampler, steps, seed, spacing, precision)
                     for seed in chosen]
        seconds = (time.perf_counter() - start) / len(chosen)
        return *take_scores(pipe, real, speech, encoder, generated), seconds

    def resampled(units: dict[str, list[np.ndarray]]) -> dict[str, np.ndarray]:
        return {key: resampled_distances(real[key], units[key], resamples=BOOTSTRAP_RESAMPLES)
                for key in ("fgd_raw", "fgd")}

    def interval(units: dict[str, list[np.ndarray]]) -> list[tuple[float, float]]:
        """Paired with the reference: the same seed of the same resamples picks the same seeds."""
        distances = resampled(units)
        return [change_interval(reference_distances[key], distances[key]) for key in ("fgd_raw", "fgd")]

    reference, reference_units, _ = run("sequential", "ddim", 50, seeds)
    reference_distances = resampled(reference_units)
    noise_floor, floor_units, _ = run("sequential", "ddim", 50, [s + 100 for s in seeds])
    rows = [("sequential DDIM 50 linear", reference, None),
            ("sequential DDIM 50 linear, other seeds", noise_floor, None)]
    intervals = {"sequential DDIM 50 linear, other seeds (unpaired)": interval(floor_units)}
    for text in settings:
        parts = text.split(":")
        schedule, sampler, steps, spacing, precision = [*parts, *["linear", "float32"][len(parts) - 3:]]
        result, units, seconds = run(schedule, sampler, int(steps), seeds, spacing, precision)
        name = "DPM-Solver++(2M)" if sampler == "dpmpp" else sampler.upper()
        label = f"{schedule} {name} {steps} {spacing}" + ("" if precision == "float32" else f" {precision}")
        rows.append((label, result, seconds))
        intervals[label] = interval(units)
    print(f"\nwhole takes: {len(takes)} takes, {len(seeds)} seeds")
    print("| schedule and setting | FGD raw | vs DDIM 50 | FGD encoded | vs DDIM 50 | timing | vs DDIM 50 "
          "| s / seed |")
    print("|---|---|---|---|---|---|---|---|")
    print_rows(rows, reference)
    print(f"\npaired bootstrap over the {len(seeds)} seeds ({BOOTSTRAP_RESAMPLES} resamples): 90 % interval "
          "of each FGD's change from sequential DDIM 50")
    print("| schedule and setting | FGD raw | FGD encoded |")
    print("|---|---|---|")
    for label, pair in intervals.items():
        cells = " | ".join(f"{low:+.1%} to {high:+.1%}" for low, high in pair)
        print(f"| {label} | {cells} |", flush=True)


def print_rows(rows, reference) -> None:
    for label, result, seconds in rows:
        cells = []
        for key in ("fgd_raw", "fgd", "timing"):
            change = (result[key] - reference[key]) / abs(reference[key])
            cells += [f"{result[key]:.4g}", f"{change:+.1%}"]
        timing_cell = "" if seconds is None else f"{seconds:.2f}"
        print(f"| {label} | " + " | ".join(cells) + f" | {timing_cell} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", nargs="*", default=["ddim:25:linear", "ddim:25:sqrt", "ddim:10:sqrt",
                                                          "dpmpp:25:sqrt", "dpmpp:10:sqrt"],
                        help="clip by clip (sampler:steps[:spacing]), against DDIM 50 with linear spacing")
    parser.add_argument("--schedules", nargs="*",
                        default=["sequential:ddim:25:linear", "parallel:ddim:25:linear",
                                 "parallel:ddim:25:sqrt", "parallel:ddim:50:linear"],
                        help="whole takes through generate's schedules "
                             "(schedule:sampler:steps[:spacing[:precision]])")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--x0-path", action="store_true",
                        help="also print where along a fine DDIM chain the x0 estimate moves")
    parser.add_argument("--corpora", nargs="+", default=["synthetic", "zeggs"],
                        choices=["synthetic", "zeggs"])
    parser.add_argument("--workdir", type=Path, help="keep the trained models here between runs")
    parser.add_argument("--fgd-steps", type=int, default=600, help="training steps of the FGD encoder")
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1), help="torch threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"# {machine_line()}, torch threads {torch.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.1f} at start")
    seeds = list(range(args.seeds))
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.workdir or Path(scratch)
        for corpus in args.corpora:
            setup = synthetic_setup if corpus == "synthetic" else zeggs_setup
            pipe, cache, speech, encoder_dir = setup(folder / corpus, args.fgd_steps)
            encoder = load_motion_encoder(encoder_dir)
            if args.x0_path:
                x0_path(pipe, speech)
            if not args.settings:
                if args.schedules:
                    splits = ("val", "test") if corpus == "synthetic" else ("train",)
                    schedule_table(pipe, cache, splits, speech, encoder, args.schedules, seeds)
                continue
            reference, _ = measure(pipe, speech, encoder, "ddim", 50, seeds)
            noise_floor, _ = measure(pipe, speech, encoder, "ddim", 50, [s + 100 for s in seeds])
            measured = "BeatAlign vs stroke onsets" if speech.onsets else "speed-onset correlation"
            print(f"\n{corpus}: {len(speech.start)} clips of {pipe.clip_frames} frames, {args.seeds} seeds; "
                  f"timing = {measured}")
            print("| setting | FGD raw | vs DDIM 50 | FGD encoded | vs DDIM 50 | timing | vs DDIM 50 "
                  "| s / batch |")
            print("|---|---|---|---|---|---|---|---|")
            rows = [("DDIM 50 linear", reference, None), ("DDIM 50 linear, other seeds", noise_floor, None)]
            for text in args.settings:
                sampler, steps, *spacing = text.split(":")
                spacing = spacing[0] if spacing else "linear"
                result, seconds = measure(pipe, speech, encoder, sampler, int(steps), seeds, spacing)
                name = "DPM-Solver++(2M)" if sampler == "dpmpp" else sampler.upper()
                rows.append((f"{name} {steps} {spacing}", result, seconds))
            print_rows(rows, reference)
            if args.schedules:
                splits = ("val", "test") if corpus == "synthetic" else ("train",)
                schedule_table(pipe, cache, splits, speech, encoder, args.schedules, seeds)


if __name__ == "__main__":
    main()
