"""Interrupting ``save_belief`` at each of its file-system steps (for tests/test_faults.py).

Imported, it gives the step counter and the instrumentation. Run as a script,
``python tests/save_faults.py FOLDER COUNT``, it is the crash driver: for each
step k = 1..COUNT it forks a child that saves the new state over
``FOLDER/step<k>/belief.npz`` and dies with ``os._exit`` at step k (no
exception, no clean-up, no buffered data flushed), and checks that the child
died there. The driver is a process of its own, started with one BLAS thread
and without pydrake, so that it has a single thread when it forks (forking a
multi-threaded process, such as pytest's with pydrake loaded, can deadlock the
child).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, save_belief

CRASH_STATUS = 17


class StepCounter:
    """Counts save_belief's write steps and calls ``crash(step)`` at the ``fail_at``-th (1-based; None: never)."""

    def __init__(self, fail_at: int | None = None, crash: Callable[[str], None] | None = None):
        self.fail_at = fail_at
        self.crash = crash
        self.steps: list[str] = []

    def step(self, what: str) -> None:
        self.steps.append(what)
        if len(self.steps) == self.fail_at:
            self.crash(what)


class CountedStream:
    """A file object whose writes and flushes are steps (everything else is the real file's)."""

    def __init__(self, stream, counter: StepCounter):
        self._stream = stream
        self._counter = counter

    def write(self, data):
        self._counter.step("write")
        return self._stream.write(data)

    def flush(self):
        self._counter.step("flush")
        return self._stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self._stream.close()
        return False

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def instrumented(counter: StepCounter) -> Iterator[StepCounter]:
    """Within the block, every file-system call save_belief makes is a counted step."""
    real = {
        "mkstemp": tempfile.mkstemp,
        "fdopen": os.fdopen,
        "chmod": os.chmod,
        "fsync": os.fsync,
        "replace": os.replace,
    }

    def counted(name):
        def call(*args, **kwargs):
            counter.step(name)
            return real[name](*args, **kwargs)

        return call

    tempfile.mkstemp = counted("mkstemp")
    os.fdopen = lambda *args, **kwargs: CountedStream(real["fdopen"](*args, **kwargs), counter)
    os.chmod, os.fsync, os.replace = counted("chmod"), counted("fsync"), counted("replace")
    try:
        yield counter
    finally:
        tempfile.mkstemp = real["mkstemp"]
        os.fdopen, os.chmod, os.fsync, os.replace = real["fdopen"], real["chmod"], real["fsync"], real["replace"]


def belief_state(seed: int) -> tuple[OccupancyGrid, list[ObjectBelief]]:
    """A grid with evidence and one object belief, the same for the same seed."""
    rng = np.random.default_rng(seed)
    occupancy = OccupancyGrid(VoxelGrid((12, 10, 8), 0.05), prior=0.3)
    occupancy.set_probabilities(
        rng.uniform(0.05, 0.95, occupancy.grid.shape), observed=rng.random(occupancy.grid.shape) < 0.6
    )
    beliefs = [
        ObjectBelief(
            [rng.choice(960, size=20, replace=False) for _ in range(30)],
            rng.random(30) + 0.1,
            labels=list(range(30)),
            name=f"object{seed}",
        )
    ]
    return occupancy, beliefs


OLD_SEED, NEW_SEED = 1, 2


def thread_count() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("Threads:"):
                return int(line.split()[1])
    return 1


def crash_at_every_step(folder: Path, count: int) -> list[str]:
    """Fork one child per step; returns a problem per step whose child did not die there (empty: all did)."""
    new = belief_state(NEW_SEED)
    problems = []
    for k in range(1, count + 1):
        target = folder / f"step{k}" / "belief.npz"
        pid = os.fork()
        if pid == 0:
            try:
                with instrumented(StepCounter(k, lambda what: os._exit(CRASH_STATUS))):
                    save_belief(target, *new)
            finally:
                os._exit(0)  # the save finished without reaching step k
        _, status = os.waitpid(pid, 0)
        if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == CRASH_STATUS):
            problems.append(f"step {k}: child status {status}")
    return problems


if __name__ == "__main__":
    if thread_count() != 1:
        sys.exit(f"the crash driver has {thread_count()} threads; fork needs a single-threaded process")
    found = crash_at_every_step(Path(sys.argv[1]), int(sys.argv[2]))
    print("\n".join(found) or "every child died at its step")
    sys.exit(1 if found else 0)
