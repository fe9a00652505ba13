"""Speech features computed in a forked process (``ohgesture.features.prefetch``): the same rows, bit for
bit, as the pipeline's own streams compute in process, on real speech; a failing child gives None so
that the pipeline computes them itself; and only a fresh single-threaded process forks. The forking
runs in a fresh interpreter: this one has torch's threads, where forking is refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from ohgesture.features import prefetch

RECORD = {
    "fps": 20.0,
    "audio_features": ["acoustic", "speech"],
    "acoustic_settings": {"n_mels": 64, "n_mfcc": 40, "prosody": True, "onsets": True},
    "preprocess": {"speech_encoder": "whisper", "speech_encoder_path": None, "speech_encoder_layer": None},
}
COMPARE = """
import sys
import numpy as np
from ohgesture.features import prefetch
from ohgesture.features.audio import load_audio
from ohgesture.features.incremental import checkpoint_feature_stream
from ohgesture.features.speech_encoder import checkpoint_speech_encoder

record, path = {record!r}, {path!r}
speech = load_audio(path)[: 21 * 16000]  # three of the Whisper encoder's windows
outcome = prefetch.start(record, speech)
features = outcome.result()
if features is None:
    print("none", outcome.process.exitcode)
    sys.exit()
stream = checkpoint_feature_stream(record, lambda: checkpoint_speech_encoder(record))
stream.push(speech)
stream.end()
expected, got = stream.rows(0, stream.total_frames), features.rows(0, features.total_frames)
print(features.received == len(speech), features.total_frames, sorted(got),
      all(np.array_equal(got[name], expected[name]) for name in expected),
      np.array_equal(features.rows(100, 150)["speech"], expected["speech"][100:150]))
"""


def run_fresh(script: str) -> list[str]:
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def test_the_childs_rows_are_the_pipelines_bit_for_bit(data_dir):
    path = str(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")
    assert run_fresh(COMPARE.format(record=RECORD, path=path)) == ["True", "420", "['acoustic',", "'speech']",
                                                                    "True", "True"]


def test_a_child_that_fails_gives_none_and_ends(data_dir, tmp_path):
    broken = {**RECORD, "preprocess": {**RECORD["preprocess"], "speech_encoder_path": str(tmp_path / "none")}}
    path = str(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")
    assert run_fresh(COMPARE.format(record=broken, path=path)) == ["none", "0"]


def test_only_a_fresh_single_threaded_process_forks():
    import torch  # noqa: F401  (as in any program that has begun generating)

    assert prefetch.start(RECORD, np.zeros(16000, np.float32)) is None
    script = ("import threading, time\n"
              "from ohgesture.features.prefetch import can_prefetch\n"
              "fresh = can_prefetch()\n"
              "worker = threading.Thread(target=time.sleep, args=(1,)); worker.start()\n"
              "threaded = can_prefetch(); worker.join()\n"
              "import torch\n"
              "print(fresh, threaded, can_prefetch())\n")
    assert run_fresh(script) == ["True", "False", "False"]
