"""A file's speech features computed in a forked process while this one imports torch and the model.

A fresh ``ohgesture generate`` spends about 2 s importing torch and building its model, on one core;
the speech features (the acoustic analyses and the Whisper encoder: about 1.5 s for a minute of
speech) need neither. :func:`start` forks a process that computes them with the code the pipeline
runs in process (:func:`~ohgesture.features.incremental.checkpoint_feature_stream`), so the rows are
the same bit for bit, and :meth:`Prefetch.result` collects them.

It forks only where that can pay and is safe (:func:`can_prefetch`): on Linux, before torch is
imported, from a process with one thread (a forked copy of a thread pool, torch's or the speech
encoder's, would wait forever for threads the child does not have). Where it does not fork, or the
child fails in any way, there are no features to collect and the pipeline computes them itself, so a
problem is reported as it would be without the prefetch.
"""

from __future__ import annotations

import multiprocessing
import signal
import sys
import threading
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from ohgesture.features.incremental import FinishedFeatures, checkpoint_feature_stream
from ohgesture.features.speech_encoder import checkpoint_speech_encoder


def can_prefetch() -> bool:
    """Whether forking now can gain and is safe: Linux, torch not yet imported, a single thread."""
    return sys.platform == "linux" and "torch" not in sys.modules and threading.active_count() == 1


class Prefetch:
    """The child process computing the features, and the end of the pipe its rows come back by."""

    def __init__(self, process: multiprocessing.process.BaseProcess, rows: Connection) -> None:
        self.process, self.rows = process, rows

    def result(self) -> FinishedFeatures | None:
        """The features, waiting for them if need be; None where the child failed."""
        try:
            outcome = self.rows.recv()
        except EOFError:  # the child died before sending (killed, out of memory)
            outcome = None
        finally:
            self.rows.close()
            self.process.join()
        return outcome if isinstance(outcome, FinishedFeatures) else None


def start(record: dict[str, Any], samples: np.ndarray) -> Prefetch | None:
    """Fork a process computing the features of 16 kHz ``samples`` that a checkpoint's ``config.json``
    ``record`` asks for; None where :func:`can_prefetch` says not to."""
    if not can_prefetch():
        return None
    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    process = context.Process(target=_compute, args=(record, samples, sender), daemon=True)
    process.start()
    sender.close()  # the child holds its own copy; EOF comes when it exits
    return Prefetch(process, receiver)


def _compute(record: dict[str, Any], samples: np.ndarray, sender: Connection) -> None:
    # Ctrl-C is the parent's to handle (one line, as ever); it ends this daemonic child as it exits.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        stream = checkpoint_feature_stream(record, lambda: checkpoint_speech_encoder(record))
        stream.push(samples)
        stream.end()
        outcome: FinishedFeatures | None = FinishedFeatures.of(stream)
    except Exception:  # the pipeline computes them again and reports the problem itself
        outcome = None
    sender.send(outcome)
