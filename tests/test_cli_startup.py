"""The command line starts light: ``--help`` imports no subcommand, ``info`` on a BVH or audio file or a
checkpoint loads neither torch nor the models (torch alone takes over a second to import), and
``generate`` writing BVH loads none of the glTF mannequin's and the video's libraries (trimesh,
matplotlib: a second more), nor librosa and numba (the speech features do without them: 2 s more).
Where numba cannot write its own cache folder the CLI gives it a temporary one (librosa's import fails
without; ``evaluate`` uses it)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import soundfile

from ohgesture.cli import COMMANDS, build_parser, chosen_command, main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, synthesize_take, write_corpus
from ohgesture.motion import read_bvh
from ohgesture.pipeline import GesturePipeline
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

HEAVY = ("torch", "ohgesture.models", "ohgesture.pipeline")
WRITERS = ("trimesh", "matplotlib", "pygltflib", "ohgesture.export.gltf_writer", "ohgesture.render.video")
ANALYSIS = ("librosa", "numba", "scipy.signal")  # the speech features need none of them (2 s of start-up)
TINY = Path(__file__).resolve().parents[1] / "configs" / "ohgesture_tiny.yaml"


def modules_loaded_by(argv: list[str], heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """Which of the ``heavy`` modules a fresh interpreter holds after running ``ohgesture ARGV`` (which must
    succeed: a refusal could come before anything heavy is needed)."""
    script = (
        "import sys\n"
        "from ohgesture.cli import main\n"
        "try:\n"
        f"    code = main({argv!r})\n"
        "except SystemExit as stop:\n"
        "    code = stop.code\n"
        f"print(code or 0, ' '.join(name for name in {heavy!r} if name in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    code, *loaded = result.stdout.splitlines()[-1].split()
    assert code == "0", result.stderr
    return loaded


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A tiny OHGesture trained for a step on a synthetic corpus, saved as training saves it."""
    root = tmp_path_factory.mktemp("startup")
    write_corpus(root / "corpus", takes=4, seconds=3.0, seed=1)
    preprocess("folder", root / "corpus", root / "cache", PreprocessSettings(fps=15.0, speech_encoder=None,
                                                                             text=False))
    config = load_config(TrainConfig, TINY, ["train.steps=1", "train.batch_size=4", "train.warmup_steps=1",
                                             "data.clip_frames=30"])
    Trainer(config, root / "cache", root / "run").fit()
    return root / "run" / "checkpoint"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_is_listed_with_the_summary_its_own_parser_gives(name):
    """Top-level help built from the module's parser equals the one built from the summary table."""
    assert build_parser(name).format_help() == build_parser().format_help()


def test_the_command_is_the_first_argument_that_is_not_an_option():
    assert chosen_command(["generate", "--audio", "info"]) == "generate"
    assert chosen_command(["--help"]) is None
    assert chosen_command(["nonsense", "info"]) is None


def test_the_parsers_sampler_names_are_the_diffusion_cores():
    from ohgesture.diffusion import SAMPLERS
    from ohgesture.generation_options import SAMPLERS as OFFERED

    assert OFFERED == SAMPLERS


def test_help_and_info_on_motion_and_audio_load_no_torch(data_dir):
    assert modules_loaded_by(["--help"]) == []
    assert modules_loaded_by(["info", str(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh")]) == []
    assert modules_loaded_by(["info", str(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")]) == []


def test_info_on_a_trained_checkpoint_loads_no_torch(checkpoint):
    assert modules_loaded_by(["info", str(checkpoint)]) == []


def test_info_counts_the_values_of_the_model_the_checkpoint_builds(checkpoint, capsys):
    """From the weights' header, without torch; here against the model generation builds and loads."""
    assert main(["info", str(checkpoint)]) == 0
    summary = dict(line.strip().split(": ", 1) for line in capsys.readouterr().out.splitlines())
    model = GesturePipeline(checkpoint).model
    assert summary["parameters"] == f"{sum(value.numel() for value in model.state_dict().values()):,}"
    assert summary["weights"] == "fit config.json (the model they were saved as)"


def test_generate_to_bvh_loads_no_gltf_video_or_audio_analysis_library(checkpoint, tmp_path):
    talk, out = tmp_path / "talk.wav", tmp_path / "take.bvh"
    soundfile.write(talk, synthesize_take(7, seconds=2.5, seed=2).audio, SAMPLE_RATE)
    argv = ["generate", "--checkpoint", str(checkpoint), "--audio", str(talk), "--steps", "2",
            "--out", str(out)]
    assert modules_loaded_by(argv, WRITERS + ANALYSIS) == []
    assert read_bvh(out).num_frames == round(2.5 * 15)


@pytest.fixture(scope="module")
def whisper_checkpoint(tmp_path_factory) -> Path:
    """A tiny OHGesture on acoustic and Whisper features, trained for a step."""
    root = tmp_path_factory.mktemp("whisper")
    write_corpus(root / "corpus", takes=2, seconds=3.0, seed=3)
    preprocess("folder", root / "corpus", root / "cache", PreprocessSettings(fps=15.0, text=False))
    config = load_config(TrainConfig, TINY, ["train.steps=1", "train.batch_size=2", "train.warmup_steps=1",
                                             "data.clip_frames=30"])
    Trainer(config, root / "cache", root / "run").fit()
    return root / "run" / "checkpoint"


def test_generate_computes_the_features_beside_torchs_import_with_the_same_result(whisper_checkpoint,
                                                                                   tmp_path):
    """A fresh ``generate`` never loads the speech encoder itself (a forked child computes the features
    while torch loads: features.prefetch), and writes what a call in this process writes, where torch
    is loaded, nothing is forked and the pipeline computes the features."""
    talk = tmp_path / "talk.wav"
    soundfile.write(talk, synthesize_take(4, seconds=4.0, seed=5).audio, SAMPLE_RATE)
    argv = ["generate", "--checkpoint", str(whisper_checkpoint), "--audio", str(talk), "--steps", "2"]
    fresh, here = tmp_path / "fresh.bvh", tmp_path / "here.bvh"
    assert modules_loaded_by([*argv, "--out", str(fresh)], ("ctranslate2", "faster_whisper")) == []
    assert main([*argv, "--out", str(here)]) == 0
    assert fresh.read_bytes() == here.read_bytes()


def test_the_chosen_command_still_parses_and_runs(tmp_path):
    missing = tmp_path / "missing.bvh"
    result = subprocess.run([sys.executable, "-m", "ohgesture", "info", str(missing)], capture_output=True,
                            text=True)
    assert result.returncode == 2
    assert result.stderr.startswith("ohgesture info: error: ") and str(missing) in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def numba_cache_dir_seen(tmp_path: Path, cache_home: Path) -> str:
    """numba's cache folder (its config, as librosa's functions will use it) after the CLI started."""
    script = "import ohgesture.cli\nimport numba\nprint(numba.config.CACHE_DIR)\n"
    env = {key: value for key, value in os.environ.items() if key != "NUMBA_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(cache_home), TMPDIR=str(tmp_path))
    command = [sys.executable, "-c", script]
    result = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
    return result.stdout.splitlines()[-1]


def test_numba_caches_in_a_temporary_folder_only_where_its_cache_home_cannot_be_written(tmp_path):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    assert numba_cache_dir_seen(tmp_path, tmp_path / "home" / ".cache") == ""  # numba's own choice
    assert numba_cache_dir_seen(tmp_path, blocker / ".cache") == str(tmp_path / f"numba-cache-{os.getuid()}")
