"""The training process: signals stop a training at its next step, and its thread counts.

SIGINT/SIGTERM stop a training (both learners) at its next step, which then writes its checkpoint
(:class:`StopOnSignal`); :func:`training_threads` runs a training on its own torch and simulator
(numba) thread counts.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from types import FrameType
from typing import Any

import numba
import torch

__all__ = ["StopOnSignal", "training_threads"]


@contextlib.contextmanager
def training_threads(torch_threads: int, sim_threads: int) -> Iterator[None]:
    """Run the block with ``torch_threads`` torch threads and ``sim_threads`` simulator (numba)
    threads (at most the ``NUMBA_NUM_THREADS`` numba started with); both restored after."""
    old_torch, old_sim = torch.get_num_threads(), numba.get_num_threads()
    try:
        torch.set_num_threads(torch_threads)
        numba.set_num_threads(min(sim_threads, numba.config.NUMBA_NUM_THREADS))
        yield
    finally:
        torch.set_num_threads(old_torch)
        numba.set_num_threads(old_sim)


class StopOnSignal:
    """Within the block, SIGINT/SIGTERM set :attr:`requested` (and :attr:`signal`) instead of
    interrupting; a second signal raises ``KeyboardInterrupt`` as usual. The handlers in place
    before are restored on exit."""

    def __init__(self) -> None:
        self.requested = False
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            signal.signal(signum, self._old.get(signum, signal.SIG_DFL))
            raise KeyboardInterrupt
        self.requested, self.signal = True, signum
        print(f"\nsignal {signum}: stopping at the next step and writing the checkpoint",
              file=sys.stderr, flush=True)

    def __enter__(self) -> StopOnSignal:
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handler)
            except ValueError:  # not the main thread
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
