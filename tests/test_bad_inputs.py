"""Bad inputs and faults, command by command, through the command line (issue 16).

Every case asserts what a user sees: a non-zero exit, ONE line on stderr (no traceback) naming the file
or option at fault, no output left behind, and for the data-loss cases that nothing existing changed.
The commands run in process (``ohgesture.cli.main``) except where a real second process is the point:
two runs racing for one output, and a full disk (a file-size limit set in the child only).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from safetensors.numpy import load_file as load_numpy
from safetensors.numpy import save_file as save_numpy

from ohgesture.atomic import atomic_path, refuse_replacing
from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.errors import InputFileError
from ohgesture.features.cache import FeatureCache
from ohgesture.motion import read_bvh, write_bvh
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "ohgesture_tiny.yaml"
TINY = ["train.steps=2", "train.batch_size=4", "train.warmup_steps=1", "model.ohgesture.latent=64",
        "model.ohgesture.emotion_dim=16", "model.ohgesture.seed_dim=48",
        "model.ohgesture.ff=64", "data.clip_frames=30"]


# -- shared inputs: one tiny corpus, cache and checkpoint for the whole module -------------------------

@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=4, seconds=4.0, seed=1)
    return root


@pytest.fixture(scope="module")
def cache(corpus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cache") / "cache"
    preprocess("folder", corpus, out, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    return out


@pytest.fixture(scope="module")
def run_dir(cache, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    config = load_config(TrainConfig, CONFIG, TINY)
    Trainer(config, cache, out).fit()
    return out


@pytest.fixture(scope="module")
def checkpoint(run_dir) -> Path:
    return run_dir / "checkpoint"


@pytest.fixture(scope="module")
def speech(corpus) -> Path:
    return sorted(corpus.glob("*.wav"))[0]


@pytest.fixture(scope="module")
def motion_file(corpus) -> Path:
    return sorted(corpus.glob("*.bvh"))[0]


def broken_copy(checkpoint: Path, folder: Path, damage) -> Path:
    """A copy of the checkpoint with ``damage(copy)`` done to it."""
    copy = folder / "broken"
    shutil.copytree(checkpoint, copy)
    damage(copy)
    return copy


# -- what every refusal must look like -------------------------------------------------------------------

def message_lines(err: str) -> list[str]:
    """The lines of stderr that are not progress bars."""
    return [line for line in err.splitlines() if line.strip() and "%|" not in line]


def refused(capsys, argv: list[str], *named: object) -> str:
    """Run ``ohgesture argv``: a non-zero exit and one stderr line, no traceback, naming each of ``named``."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:  # argparse refuses at parse time by exiting
        code = stop.code
    err = capsys.readouterr().err
    lines = message_lines(err)
    assert code != 0, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for name in named:
        assert str(name) in lines[0], lines[0]
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# -- data loss ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("second", ["--npz", "--video"])
def test_generate_refuses_two_outputs_naming_one_file(capsys, tmp_path, checkpoint, speech, second):
    out = tmp_path / "take.bvh"
    refused(capsys, ["generate", "--checkpoint", checkpoint, "--audio", speech, "--out", out, second, out],
            out, "--out", second)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_output_that_is_an_input_is_refused_even_with_force(capsys, tmp_path, checkpoint, speech):
    audio = tmp_path / "speech.wav"
    shutil.copy(speech, audio)
    before = audio.read_bytes()
    refused(capsys, ["generate", "--checkpoint", checkpoint, "--audio", audio, "--out", tmp_path / "a.bvh",
                     "--npz", audio, "--force"], audio, "--audio")
    assert audio.read_bytes() == before


def test_evaluate_refuses_a_report_whose_table_is_itself(capsys, tmp_path, checkpoint, cache):
    report = tmp_path / "r.md"
    refused(capsys, ["evaluate", "--checkpoint", checkpoint, "--data", cache, "--out", report], report)
    assert list(tmp_path.iterdir()) == []


def test_preprocess_redoes_a_take_whose_audio_changed(capsys, tmp_path, corpus):
    root = tmp_path / "corpus"
    shutil.copytree(corpus, root)
    out = tmp_path / "cache"
    args = ["preprocess", "--dataset", "folder", "--root", root, "--out", out, "--speech-encoder", "none",
            "--no-text", "--fps", "15"]
    assert main([str(a) for a in args]) == 0
    take = sorted((out / "takes").iterdir())[0]
    first = take.read_bytes()
    wav = root / f"{take.stem}.wav"
    samples, rate = sf.read(wav, dtype="float32")
    sf.write(wav, samples[::-1].copy(), rate, subtype="FLOAT")  # same length, other speech
    assert main([str(a) for a in args]) == 0
    capsys.readouterr()
    assert take.read_bytes() != first
    stamps = [p.stat().st_mtime_ns for p in sorted((out / "takes").iterdir())]
    assert main([str(a) for a in args]) == 0  # unchanged inputs: nothing made again
    assert [p.stat().st_mtime_ns for p in sorted((out / "takes").iterdir())] == stamps


def test_preprocess_refuses_a_cache_made_with_other_settings(capsys, tmp_path, corpus, cache):
    copy = tmp_path / "cache"
    shutil.copytree(cache, copy)
    before = snapshot(copy)
    line = refused(capsys, ["preprocess", "--dataset", "folder", "--root", corpus, "--out", copy,
                            "--speech-encoder", "none", "--no-text", "--fps", "20"], copy, "fps 15.0 -> 20.0",
                   "--force")
    assert "cannot resume" in line
    assert snapshot(copy) == before


def test_an_output_created_during_the_run_is_not_replaced(tmp_path):
    """The refuse-to-overwrite check holds at the final rename, not only at start-up."""
    target = tmp_path / "take.bvh"
    refuse_replacing([target])
    with pytest.raises(InputFileError, match="created by another program meanwhile"), \
            atomic_path(target) as temporary:
        temporary.write_text("ours")
        target.write_text("theirs")  # another run finished first
    assert target.read_text() == "theirs"
    assert list(tmp_path.iterdir()) == [target]


def cli_process(args: list[object], **options) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    return subprocess.Popen([sys.executable, "-m", "ohgesture", *map(str, args)], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **options)


def test_two_concurrent_generate_runs_cannot_both_write_one_file(tmp_path, checkpoint, speech):
    samples, rate = sf.read(speech, dtype="float32")
    short = float_wav(tmp_path.parent / f"{tmp_path.name}-speech.wav", samples[: int(1.5 * rate)])
    out = tmp_path / "take.bvh"
    args = ["generate", "--checkpoint", checkpoint, "--audio", short, "--out", out, "--steps", "1"]
    runs = [cli_process([*args, "--seed", str(seed)]) for seed in (1, 2)]
    results = [(run.wait(timeout=300), *run.communicate()) for run in runs]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], results
    [(_, _, loser)] = [r for r in results if r[0] == 2]
    assert len(message_lines(loser)) == 1 and "Traceback" not in loser and str(out) in loser, loser
    assert "created by another program meanwhile" in loser or "exists already" in loser  # rename or start-up
    winner = next(r for r in results if r[0] == 0)
    assert "wrote" in winner[1] and read_bvh(out).num_frames > 0
    assert list(tmp_path.iterdir()) == [out]


def fill_up_at(limit: int):
    """A child process whose files may not grow past ``limit`` bytes: writes fail as on a full disk."""
    def limited() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG, not death by signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return limited


@pytest.mark.parametrize("command", ["train", "preprocess"])
def test_a_full_disk_is_one_line(tmp_path, cache, corpus, command):
    out = tmp_path / "out"
    if command == "train":
        args = ["train", "--config", CONFIG, "--data", cache, "--out", out,
                *TINY]
    else:
        args = ["preprocess", "--dataset", "folder", "--root", corpus, "--out", out,
                "--speech-encoder", "none", "--no-text"]
    run = cli_process(args, preexec_fn=fill_up_at(20_000))
    _, err = run.communicate(timeout=300)
    lines = message_lines(err)
    assert run.returncode == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "File too large" in lines[0] or "cannot be written" in lines[0]


# -- tracebacks become one line ----------------------------------------------------------------------------

PARSE_TIME = [
    (["generate", "--steps", "0"], "--steps"),
    (["generate", "--steps", "-3"], "--steps"),
    (["generate", "--guidance", "nan"], "--guidance"),
    (["generate", "--mix", "inf"], "--mix"),
    (["generate", "--mix", "1.5"], "--mix"),
    (["generate", "--seed", "-1"], "--seed"),
    (["evaluate", "--steps", "0"], "--steps"),
    (["evaluate", "--guidance", "inf"], "--guidance"),
    (["preprocess", "--fps", "0"], "--fps"),
    (["preprocess", "--fps", "-5"], "--fps"),
    (["preprocess", "--workers", "0"], "--workers"),
    (["synthesize", "--fps", "0"], "--fps"),
    (["synthesize", "--takes", "0"], "--takes"),
    (["train", "--max-steps", "0"], "--max-steps"),
    (["train-fgd", "--lr", "0"], "--lr"),
]
REQUIRED = {"generate": ["--checkpoint", "C", "--audio", "A.wav", "--out", "O.bvh"],
            "evaluate": ["--checkpoint", "C", "--data", "D", "--out", "r.json"],
            "preprocess": ["--dataset", "folder", "--root", "R"],
            "synthesize": [], "train": ["--config", "c.yaml", "--data", "D"], "train-fgd": ["--data", "D"]}


@pytest.mark.parametrize(("argv", "option"), PARSE_TIME, ids=[" ".join(a) for a, _ in PARSE_TIME])
def test_numeric_options_are_refused_at_parse_time(capsys, tmp_path, argv, option):
    command, *values = argv
    out = tmp_path / "out"
    outs = [] if "--out" in REQUIRED[command] else ["--out", out]
    line = refused(capsys, [command, *REQUIRED[command], *outs, *values], option, values[-1])
    assert "valid range" in line or "not a finite number" in line
    assert list(tmp_path.iterdir()) == []  # e.g. no empty cache folder


def test_steps_beyond_the_trained_chain_are_refused(capsys, tmp_path, checkpoint, speech):
    out = tmp_path / "take.bvh"
    refused(capsys, ["generate", "--checkpoint", checkpoint, "--audio", speech, "--out", out,
                     "--steps", 5000], "5000", "1000")
    assert not out.exists()


def float_wav(path: Path, samples: np.ndarray) -> Path:
    sf.write(path, samples.astype(np.float32), 16000, subtype="FLOAT")
    return path


@pytest.fixture()
def nan_wav(tmp_path) -> Path:
    samples = np.sin(np.linspace(0, 800, 32000))
    samples[1234] = np.nan
    return float_wav(tmp_path / "nan.wav", samples)


@pytest.mark.parametrize("command", ["generate", "transcribe", "render", "view"])
def test_audio_with_nan_samples_is_refused_naming_the_file(capsys, tmp_path, checkpoint, motion_file, nan_wav,
                                                          command):
    suffix = {"generate": "bvh", "transcribe": "json", "render": "mp4", "view": "html"}[command]
    out = tmp_path / f"o.{suffix}"
    argv = {"generate": ["generate", "--checkpoint", checkpoint, "--audio", nan_wav, "--out", out],
            "transcribe": ["transcribe", nan_wav, "--out", out],
            "render": ["render", motion_file, "--audio", nan_wav, "--out", out],
            "view": ["view", motion_file, "--audio", nan_wav, "--out", out]}[command]
    refused(capsys, argv, nan_wav, "NaN")
    assert not out.exists()


def test_a_one_sample_audio_names_the_file_and_nothing_else_leaks(capsys, tmp_path, checkpoint):
    tiny = float_wav(tmp_path / "tiny.wav", np.array([0.1]))
    refused(capsys, ["generate", "--checkpoint", checkpoint, "--audio", tiny, "--out", tmp_path / "o.bvh"],
            tiny, "1 samples")


def bvh_variant(motion_file: Path, folder: Path, edit) -> Path:
    path = folder / f"bad-{edit.__name__}.bvh"
    path.write_text(edit(motion_file.read_text()))
    return path


def repeated_joint(text: str) -> str:
    names = [line.split()[1] for line in text.splitlines() if line.strip().startswith("JOINT")]
    return text.replace(f"JOINT {names[1]}\n", f"JOINT {names[0]}\n", 1)


def absurd_frame_time(text: str) -> str:
    line = next(line for line in text.splitlines() if line.startswith("Frame Time:"))
    return text.replace(line, "Frame Time: 1000000000")


def absurd_position(text: str) -> str:
    lines = text.splitlines()
    first = lines.index(next(line for line in lines if line.startswith("Frame Time:"))) + 1
    lines[first] = " ".join(["1e300", *lines[first].split()[1:]])
    return "\n".join(lines) + "\n"


BVH_PROBLEMS = {repeated_joint: "used twice", absurd_frame_time: "frame time", absurd_position: "beyond"}
BVH_USES = ["info", "render", "view", "--seed-bvh", "--reference"]


@pytest.mark.parametrize("use", BVH_USES)
@pytest.mark.parametrize("edit", list(BVH_PROBLEMS), ids=lambda edit: edit.__name__)
def test_a_malformed_bvh_is_refused_wherever_it_is_read(capsys, tmp_path, checkpoint, speech, motion_file,
                                                       use, edit):
    bad = bvh_variant(motion_file, tmp_path, edit)
    out = tmp_path / {"render": "o.mp4", "view": "o.html"}.get(use, "o.bvh")
    generate = ["generate", "--checkpoint", checkpoint, "--audio", speech, "--out", out]
    argv = {"info": ["info", bad], "render": ["render", bad, "--out", out],
            "view": ["view", bad, "--out", out],
            "--seed-bvh": [*generate, "--seed-bvh", bad],
            "--reference": [*generate, "--edit-joints", "hands", "--reference", bad]}[use]
    refused(capsys, argv, bad, BVH_PROBLEMS[edit])
    assert not out.exists()


def test_a_bvh_in_latin_1_is_refused_and_one_in_utf_16_is_read(capsys, tmp_path, motion_file):
    name = read_bvh(motion_file).skeleton.names[1]
    text = motion_file.read_text().replace(f"JOINT {name}\n", "JOINT Épaule\n", 1)
    latin = tmp_path / "latin.bvh"
    latin.write_bytes(text.encode("latin-1"))
    refused(capsys, ["info", latin], latin, "UTF-8")
    utf16 = tmp_path / "utf16.bvh"
    utf16.write_bytes(text.encode("utf-16"))  # with its byte-order mark
    assert read_bvh(utf16).skeleton.names[1] == "Épaule"


def truncate(name: str):
    def damage(copy: Path) -> None:
        data = (copy / name).read_bytes()
        (copy / name).write_bytes(data[: len(data) // 2])
    damage.__name__ = f"truncated {name}"
    return damage


def cut_end(name: str):
    """The last bytes gone: the header is whole, the data short of what it says."""
    def damage(copy: Path) -> None:
        data = (copy / name).read_bytes()
        (copy / name).write_bytes(data[:-4])
    damage.__name__ = f"end of {name} cut"
    return damage


def empty(name: str):
    def damage(copy: Path) -> None:
        (copy / name).write_bytes(b"")
    damage.__name__ = f"empty {name}"
    return damage


def garbage(name: str):
    def damage(copy: Path) -> None:
        (copy / name).write_bytes(os.urandom(4096))
    damage.__name__ = f"garbage {name}"
    return damage


def missing(name: str):
    def damage(copy: Path) -> None:
        (copy / name).unlink()
    damage.__name__ = f"no {name}"
    return damage


def edit_config(change):
    def damage(copy: Path) -> None:
        config = json.loads((copy / "config.json").read_text())
        change(config)
        (copy / "config.json").write_text(json.dumps(config))
    damage.__name__ = change.__name__
    return damage


def missing_keys(config: dict) -> None:
    del config["fps"], config["clip_frames"]


def other_width(config: dict) -> None:
    config["train_config"]["model"]["ohgesture"]["ff"] = 96  # the weights are 64 wide


def other_heads(config: dict) -> None:
    config["train_config"]["model"]["ohgesture"]["heads"] = 2  # every weight keeps its shape


def other_joint_count(config: dict) -> None:
    config["dims"]["num_joints"] += 1


DAMAGES = [(truncate("model.safetensors"), "model.safetensors"),
           (cut_end("model.safetensors"), "model.safetensors"),
           (empty("model.safetensors"), "model.safetensors"),
           (garbage("model.safetensors"), "model.safetensors"),
           (truncate("normalizer.safetensors"), "normalizer.safetensors"),
           (missing("normalizer.safetensors"), "normalizer.safetensors"),
           (missing("skeleton.bvh"), "skeleton.bvh"), (edit_config(missing_keys), "fps, clip_frames"),
           (edit_config(other_width), "do not fit"), (edit_config(other_heads), "ohgesture.heads 4 -> 2"),
           (edit_config(other_joint_count), "dims")]


@pytest.mark.parametrize("command", ["generate", "info"])
@pytest.mark.parametrize(("damage", "problem"), DAMAGES, ids=[d.__name__ for d, _ in DAMAGES])
def test_a_damaged_checkpoint_is_refused_by_loading_and_by_info(capsys, tmp_path, checkpoint, speech, command,
                                                               damage, problem):
    broken = broken_copy(checkpoint, tmp_path, damage)
    out = tmp_path / "o.bvh"
    argv = ["info", broken] if command == "info" else ["generate", "--checkpoint", broken, "--audio", speech,
                                                       "--out", out]
    refused(capsys, argv, broken, problem)
    assert not out.exists()


def without_the_model_record(copy: Path) -> None:
    """The weights as checkpoints wrote them before their header recorded the model they are."""
    weights = copy / "model.safetensors"
    save_numpy(load_numpy(weights), weights)


def test_info_of_an_older_checkpoint_loads_the_weights_into_the_model(capsys, tmp_path, checkpoint):
    """Weights without the record are checked as generation checks them: loaded into the model
    config.json builds."""
    older = broken_copy(checkpoint, tmp_path, without_the_model_record)
    assert main(["info", str(older)]) == 0
    assert "weights: fit config.json (loaded into the model it builds)" in capsys.readouterr().out
    edit_config(other_width)(older)
    refused(capsys, ["info", older], older, "weights do not fit config.json")


@pytest.mark.parametrize("index", ["{not json", '{"takes": []}'], ids=["garbage", "missing keys"])
def test_info_of_a_damaged_cache_index_is_one_line(capsys, tmp_path, cache, index):
    copy = tmp_path / "cache"
    shutil.copytree(cache, copy)
    (copy / "index.json").write_text(index)
    refused(capsys, ["info", copy], copy / "index.json", "not a cache index")


def test_resume_from_a_truncated_trainer_state_is_one_line(capsys, tmp_path, run_dir, cache):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    truncate("trainer_state.pt")(run / "checkpoint")
    before = snapshot(run)
    refused(capsys, ["train", "--config", CONFIG, "--data", cache, "--out", run,
                     "--resume", *TINY], "trainer_state.pt", "damaged")
    assert snapshot(run) == before


def as_speech_features_of_cache_version_1(config: dict) -> None:
    config["audio_features"] = ["acoustic", "speech"]
    config["cache_version"] = 1


def test_speech_features_of_an_older_cache_version_are_refused(capsys, tmp_path, checkpoint, cache, speech):
    """Version 2 changed the Whisper windows (10 s, not padded to 30 s): a model trained on version 1's
    speech features, or training on such a cache, would silently see other features than it learnt."""
    broken = broken_copy(checkpoint, tmp_path, edit_config(as_speech_features_of_cache_version_1))
    refused(capsys, ["generate", "--checkpoint", broken, "--audio", speech, "--out", tmp_path / "o.bvh"],
            broken, "cache version 1")
    old = tmp_path / "old_cache"
    shutil.copytree(cache, old)
    index = json.loads((old / "index.json").read_text())
    index["version"], index["features"]["speech"] = 1, [384]
    (old / "index.json").write_text(json.dumps(index))
    refused(capsys, ["train", "--config", CONFIG, "--data", old, "--out", tmp_path / "run", *TINY,
                     "data.audio_features=[acoustic,speech]"], old, "run preprocess again")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("command", ["train", "preprocess", "evaluate", "transcribe", "synthesize"])
def test_an_output_under_a_file_is_refused_before_any_work(capsys, tmp_path, checkpoint, cache, corpus,
                                                           speech, command):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = blocker / "inside" / "out.json"
    argv = {"train": ["train", "--config", CONFIG, "--data", cache, "--out", out],
            "preprocess": ["preprocess", "--dataset", "folder", "--root", corpus, "--out", out],
            "evaluate": ["evaluate", "--checkpoint", checkpoint, "--data", cache, "--out", out],
            "transcribe": ["transcribe", speech, "--out", out],
            "synthesize": ["synthesize", "--out", out]}[command]
    refused(capsys, argv, blocker, "not a folder")
    assert blocker.read_text() == "not a folder"


@pytest.mark.parametrize("command", ["train", "preprocess"])
def test_a_folder_output_that_is_a_file_is_refused(capsys, tmp_path, cache, corpus, command):
    out = tmp_path / "run"
    out.write_text("keep me")
    argv = {"train": ["train", "--config", CONFIG, "--data", cache, "--out", out],
            "preprocess": ["preprocess", "--dataset", "folder", "--root", corpus, "--out", out]}[command]
    refused(capsys, argv, out, "is a file")
    assert out.read_text() == "keep me"


@pytest.fixture()
def unwritable(tmp_path):
    """A folder no file can be created in: a locked one, or for root (who writes anywhere) sysfs."""
    if os.geteuid() == 0:
        folder = Path("/sys")
        try:
            with tempfile.TemporaryFile(dir=folder):
                pytest.skip("running as root, and /sys accepts files here")
        except OSError:
            yield folder
        return
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    yield folder
    folder.chmod(0o700)


@pytest.mark.parametrize("command", ["evaluate", "transcribe", "preprocess", "synthesize", "train"])
def test_a_folder_without_write_permission_is_refused_before_any_work(capsys, checkpoint, cache, corpus,
                                                                      speech, unwritable, command):
    out = unwritable / "ohgesture-out.json"
    argv = {"evaluate": ["evaluate", "--checkpoint", checkpoint, "--data", cache, "--out", out],
            "transcribe": ["transcribe", speech, "--out", out],
            "preprocess": ["preprocess", "--dataset", "folder", "--root", corpus, "--out", out],
            "synthesize": ["synthesize", "--out", out],
            "train": ["train", "--config", CONFIG, "--data", cache, "--out", out]}[command]
    refused(capsys, argv, out, "cannot be written")
    assert not out.exists()


def test_a_config_that_is_not_text_is_one_line(capsys, tmp_path, cache):
    config = tmp_path / "config.yaml"
    config.write_bytes(bytes(range(256)) * 4)
    refused(capsys, ["train", "--config", config, "--data", cache, "--out", tmp_path / "run"], config,
            "not a text")
    assert not (tmp_path / "run").exists()


def test_train_steps_of_zero_are_refused(capsys, tmp_path, cache):
    refused(capsys, ["train", "--config", CONFIG, "--data", cache,
                     "--out", tmp_path / "run", "train.steps=0"], "train.steps")
    assert not (tmp_path / "run").exists()


# -- silent wrong results ----------------------------------------------------------------------------------

def test_evaluate_refuses_a_cache_of_another_frame_rate(capsys, tmp_path, checkpoint, corpus):
    other = tmp_path / "cache20"
    preprocess("folder", corpus, other, PreprocessSettings(fps=20.0, speech_encoder=None, text=False))
    out = tmp_path / "report.json"
    refused(capsys, ["evaluate", "--checkpoint", checkpoint, "--data", other, "--out", out], other,
            "fps 15.0 -> 20.0")
    assert not out.exists()


WARNINGS = [(["--transcript", "T"], "without text"), (["--reference", "M"], "edit_joints"),
            (["--guidance", "2"], "guidance without an emotion")]


@pytest.mark.parametrize(("extra", "warning"), WARNINGS, ids=[w for _, w in WARNINGS])
def test_an_option_without_effect_is_one_warning_line(capsys, tmp_path, checkpoint, speech, motion_file,
                                                      corpus, extra, warning):
    stand_ins = {"T": sorted(corpus.glob("*.json"))[0], "M": motion_file}
    out = tmp_path / "o.bvh"
    code = main(["generate", "--checkpoint", str(checkpoint), "--audio", str(speech), "--out", str(out),
                 "--steps", "2", *[str(stand_ins.get(value, value)) for value in extra]])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "warning" in line]
    assert code == 0 and len(lines) == 1 and warning in lines[0] and "Traceback" not in err
    assert out.exists()


def test_a_take_whose_audio_is_much_shorter_is_skipped_and_listed(capsys, tmp_path, corpus):
    root = tmp_path / "corpus"
    shutil.copytree(corpus, root)
    wav = sorted(root.glob("*.wav"))[-1]
    samples, rate = sf.read(wav, dtype="float32")
    sf.write(wav, samples[: len(samples) // 8], rate, subtype="FLOAT")  # 0.5 s of a 4 s take
    assert main(["preprocess", "--dataset", "folder", "--root", str(root), "--out", str(tmp_path / "cache"),
                 "--speech-encoder", "none", "--no-text"]) == 0
    printed = capsys.readouterr().out
    assert f"skipped {wav.stem}:" in printed and "do not seem to be one recording" in printed


def test_takes_shorter_than_a_clip_are_listed_when_training(capsys, tmp_path, corpus):
    root = tmp_path / "corpus"
    shutil.copytree(corpus, root)
    short = next(path for path in sorted(root.glob("*.bvh")) if "train" in labels_row(root, path.stem))
    write_bvh(read_bvh(short).slice(0, 45), short)  # 1.5 s
    samples, rate = sf.read(short.with_suffix(".wav"), dtype="float32")
    sf.write(short.with_suffix(".wav"), samples[: int(1.5 * rate)], rate, subtype="FLOAT")
    cache = tmp_path / "cache"
    preprocess("folder", root, cache, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    code = main(["train", "--config", str(CONFIG), "--data", str(cache),
                 "--out", str(tmp_path / "run"), *TINY])
    err = capsys.readouterr().err
    assert code == 0
    [line] = [line for line in err.splitlines() if "warning" in line]
    assert f"shorter than one clip (30 frames) and left out: {short.stem}" in line


def labels_row(root: Path, name: str) -> str:
    rows = (root / "labels.csv").read_text().splitlines()
    return next(line for line in rows if line.startswith(name + ","))


# -- unclear errors ----------------------------------------------------------------------------------------

def test_a_reference_shorter_than_the_audio_is_refused_before_generating(capsys, tmp_path, checkpoint, speech,
                                                                          motion_file):
    short = tmp_path / "short.bvh"
    write_bvh(read_bvh(motion_file).slice(0, 20), short)
    out = tmp_path / "o.bvh"
    refused(capsys, ["generate", "--checkpoint", checkpoint, "--audio", speech, "--out", out,
                     "--edit-joints", "hands", "--reference", short], short, "less than the 4.00 s of speech")
    assert not out.exists()


# -- permissions -------------------------------------------------------------------------------------------

def test_outputs_follow_the_umask(checkpoint, tmp_path):
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(checkpoint.stat().st_mode) == 0o777 & ~mask
    for path in checkpoint.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path
    cached = FeatureCache(tmp_path).save("ab" * 32, np.zeros(3))
    assert stat.S_IMODE(cached.stat().st_mode) == 0o666 & ~mask
