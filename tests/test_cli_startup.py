"""The command line starts light: ``--help`` imports no subcommand, and ``info`` on a BVH or audio file
loads neither torch nor the models (torch alone takes over a second to import)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ohgesture.cli import COMMANDS, build_parser, chosen_command

HEAVY = ("torch", "ohgesture.models", "ohgesture.pipeline")


def modules_loaded_by(argv: list[str]) -> list[str]:
    """Which of the heavy modules a fresh interpreter holds after running ``ohgesture ARGV``."""
    script = (
        "import sys\n"
        "from ohgesture.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print(' '.join(name for name in {HEAVY!r} if name in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return result.stdout.splitlines()[-1].split()


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_is_listed_with_the_summary_its_own_parser_gives(name):
    """Top-level help built from the module's parser equals the one built from the summary table."""
    assert build_parser(name).format_help() == build_parser().format_help()


def test_the_command_is_the_first_argument_that_is_not_an_option():
    assert chosen_command(["generate", "--audio", "info"]) == "generate"
    assert chosen_command(["--help"]) is None
    assert chosen_command(["nonsense", "info"]) is None


def test_help_and_info_on_motion_and_audio_load_no_torch(data_dir):
    assert modules_loaded_by(["--help"]) == []
    assert modules_loaded_by(["info", str(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh")]) == []
    assert modules_loaded_by(["info", str(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")]) == []


def test_the_chosen_command_still_parses_and_runs(tmp_path):
    missing = tmp_path / "missing.bvh"
    result = subprocess.run([sys.executable, "-m", "ohgesture", "info", str(missing)], capture_output=True,
                            text=True)
    assert result.returncode == 2
    assert result.stderr.startswith("ohgesture info: error: ") and str(missing) in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
