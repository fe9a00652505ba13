"""Training: exact resume, NaN stop, incompatible checkpoints, the command line, and two-process DDP."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file, save_file

from ohgesture.checkpoint import CheckpointError, load_checkpoint
from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.train import Trainer, TrainingError, step_windows
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
QUICK = ["train.batch_size=8", "train.warmup_steps=2", "train.checkpoint_every=3", "data.clip_frames=20",
         "data.stride=10"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=8, seconds=6, seed=2)
    out = tmp_path_factory.mktemp("cache")
    preprocess("folder", root, out, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    return out


def tiny(name: str = "ohgesture", *extra: str) -> TrainConfig:
    return load_config(TrainConfig, CONFIGS / f"{name}_tiny.yaml", [*QUICK, "train.steps=6", *extra])


def test_step_windows_are_a_stream_of_permutations():
    first = [index for step in range(3) for index, _ in step_windows(step, 4, 6, seed=1)]
    assert sorted(first[:6]) == list(range(6)) and sorted(first[6:]) == sorted(first[6:])
    assert step_windows(2, 4, 6, seed=1) == step_windows(2, 4, 6, seed=1)
    assert [epoch for _, epoch in step_windows(1, 4, 6, seed=1)] == [0, 0, 1, 1]


def test_resume_continues_the_same_loss_curve(cache, tmp_path):
    straight = Trainer(tiny(), cache, tmp_path / "a").fit()
    Trainer(tiny(), cache, tmp_path / "b").fit(stop_after=3)
    assert load_checkpoint(tmp_path / "b" / "checkpoint").trainer_state()["step"] == 3
    resumed = Trainer(tiny(), cache, tmp_path / "b", resume=True).fit()
    assert len(straight) == len(resumed) == 6
    np.testing.assert_allclose(resumed, straight, rtol=1e-5)
    a = load_checkpoint(tmp_path / "a" / "checkpoint").weights
    b = load_checkpoint(tmp_path / "b" / "checkpoint").weights
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)


def test_a_nan_loss_stops_and_keeps_the_last_good_checkpoint(cache, tmp_path):
    Trainer(tiny(), cache, tmp_path / "run").fit(stop_after=3)
    before = load_checkpoint(tmp_path / "run" / "checkpoint").weights
    poisoned = tmp_path / "poisoned"
    poisoned.mkdir()
    for path in cache.iterdir():
        os.symlink(path, poisoned / path.name)
    (poisoned / "normalizer.safetensors").unlink()
    statistics = load_file(cache / "normalizer.safetensors")
    statistics["motion_mean"] = np.full_like(statistics["motion_mean"], np.nan)
    save_file(statistics, poisoned / "normalizer.safetensors")
    with pytest.raises(TrainingError, match="loss is nan at step 3"):
        Trainer(tiny(), poisoned, tmp_path / "run", resume=True).fit()
    after = load_checkpoint(tmp_path / "run" / "checkpoint").weights
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_an_incompatible_checkpoint_is_refused(cache, tmp_path):
    Trainer(tiny(), cache, tmp_path / "run").fit(stop_after=3)
    with pytest.raises(CheckpointError, match="another model"):
        Trainer(tiny("emog"), cache, tmp_path / "run", resume=True)


def test_a_checkpoint_of_other_model_settings_is_refused(cache, tmp_path):
    Trainer(tiny("emog"), cache, tmp_path / "run").fit(stop_after=3)
    with pytest.raises(CheckpointError, match="other model settings: prediction 'x0' -> 'eps'"):
        Trainer(tiny("emog", "model.emog.prediction=eps"), cache, tmp_path / "run", resume=True)
    resumed = Trainer(tiny("emog", "train.steps=8"), cache, tmp_path / "run", resume=True)  # steps may grow
    assert resumed.step == 3


def test_the_checkpoint_holds_the_ema_of_the_weights(cache, tmp_path):
    """The EMA by hand, from the weights after each step: w_ema <- d w_ema + (1 - d) w, with the warmup
    d = min(ema_decay, (1 + step) / (10 + step)); the checkpoint holds it, not the last weights."""
    trainer = Trainer(tiny("emog", "train.ema_decay=0.6"), cache, tmp_path / "run")
    ema = {name: value.clone() for name, value in trainer.model.state_dict().items()}
    for step in range(4):
        trainer.fit(stop_after=step + 1)
        decay = min(0.6, (1 + step) / (10 + step))
        for name, value in trainer.model.state_dict().items():
            ema[name] = decay * ema[name] + (1 - decay) * value if value.is_floating_point() else value
    saved = load_checkpoint(tmp_path / "run" / "checkpoint")
    assert saved.trainer_state()["step"] == 4
    for name, value in ema.items():
        torch.testing.assert_close(saved.weights[name], value, rtol=1e-5, atol=1e-6)
    last = trainer.model.state_dict()
    assert max((saved.weights[name] - last[name]).abs().max().item() for name in ema) > 1e-5  # not the last


def test_the_checkpoint_records_the_bound_of_the_normalised_training_motion(cache, tmp_path):
    """The dynamic threshold of eps sampling needs the data's 99.5th percentile of |x0|: between 1 and
    10 standard deviations for standardised motion, and reproduced from the windows by hand."""
    trainer = Trainer(tiny("emog"), cache, tmp_path / "run")
    trainer.fit(stop_after=1)
    bound = load_checkpoint(tmp_path / "run" / "checkpoint").config["x0_bound"]
    motion = torch.stack([trainer.dataset[i]["motion"] for i in range(len(trainer.dataset))])
    assert 1.0 < bound < 10.0
    assert bound == pytest.approx(float(np.quantile(motion.abs().numpy(), 0.995)), rel=0.1)


def test_cli_trains_refuses_to_overwrite_and_names_misspelt_keys(cache, tmp_path, capsys):
    flags = ["train", "--config", str(CONFIGS / "ohgesture_tiny.yaml"), "--data", str(cache),
             "--out", str(tmp_path / "run"), "--max-steps", "2"]
    assert main([*flags, *QUICK]) == 0
    assert "step 2: loss" in capsys.readouterr().out
    assert main([*flags, *QUICK]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*flags, "--force", *QUICK, "train.lrr=1"]) == 2
    assert "did you mean train.lr" in capsys.readouterr().err


DDP_SCRIPT = """
import sys, torch
import torch.distributed as dist
from ohgesture.config import load_config
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig
config = load_config(TrainConfig, sys.argv[1], sys.argv[4:])
trainer = Trainer(config, sys.argv[2], sys.argv[3])
trainer.fit()
torch.save(trainer.model.state_dict(), f"{sys.argv[3]}/rank{dist.get_rank()}.pt")
"""


@pytest.mark.slow
@pytest.mark.parametrize(("family", "port"), [("ohgesture", 29533), ("emog", 29534)])
def test_two_process_ddp_matches_one_process_with_the_same_global_batch(cache, tmp_path, family, port):
    script = tmp_path / "ddp_train.py"
    script.write_text(textwrap.dedent(DDP_SCRIPT))
    overrides = [*QUICK, "train.steps=4", "train.micro_batch=4"]
    torchrun = Path(sys.executable).with_name("torchrun")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([str(torchrun), "--nproc_per_node=2", f"--master_port={port}", str(script),
                    str(CONFIGS / f"{family}_tiny.yaml"), str(cache), str(tmp_path / "ddp"), *overrides],
                   check=True, env=env, timeout=600)
    rank0 = torch.load(tmp_path / "ddp" / "rank0.pt")
    rank1 = torch.load(tmp_path / "ddp" / "rank1.pt")
    single = Trainer(load_config(TrainConfig, CONFIGS / f"{family}_tiny.yaml", overrides), cache,
                     tmp_path / "single")
    single.fit()
    for name, value in single.model.state_dict().items():
        assert torch.equal(rank0[name], rank1[name]), name
        # 1e-4: an attention key bias has a gradient of zero in exact arithmetic (softmax ignores a
        # shift), so only rounding noise, which depends on the summation order (one process or two);
        # Adam scales it up to a step of ~lr. EMoG's joint-aware key bias (index 38 of 96) moved 1.6e-5.
        torch.testing.assert_close(rank0[name], value, atol=1e-4, rtol=1e-4)
