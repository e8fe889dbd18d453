"""Threads: readers (fuse, copy, grid probabilities) while a writer updates the same grid.

The writer updates every cell of the grid at once (a hit or a miss of the
whole grid), so every state it produces is uniform: one log-odds value in
every cell. A reader that sees a non-uniform state, a value the writer never
produced, a posterior whose occupancy disagrees with its own
``grid_probabilities()``, or a snapshot that changes after it was taken, saw a
torn state. The runs are bounded by counts of updates, not by time, and seeded.
"""

from __future__ import annotations

import collections
import copy
import pickle
import sys
import threading

import numpy as np
import pytest

from drake_belief import OccupancyGrid, VoxelGrid, fuse
from drake_belief.sensor_model import probability_from_log_odds

SIDE = 48  # 110,592 cells: a whole-grid update takes long enough for readers to land inside it
READERS = 4
READS = 500  # by each reader
MAX_WRITER_UPDATES = 100_000  # the writer updates until the readers are done, at most this often
RECHECK_AFTER = 6  # a reader re-reads what it got this many reads later (has it changed since?)


@pytest.fixture
def fast_switching():
    """Switch threads often, so that readers land inside a write (restored after)."""
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    yield
    sys.setswitchinterval(interval)


def _uniform_value(array: np.ndarray) -> float | None:
    """The one value of every cell, or None when the cells differ."""
    flat = np.asarray(array).reshape(-1)
    first = flat[0]
    return float(first) if np.all(flat == first) else None


def _digest(array: np.ndarray) -> bytes:
    return np.ascontiguousarray(array).tobytes()


class _Reader:
    """One reader thread's loop and what it found wrong (a list of messages)."""

    def __init__(self, occupancy: OccupancyGrid, seed: int):
        self.occupancy = occupancy
        self.rng = np.random.default_rng(seed)
        self.problems: list[str] = []
        self.probabilities_seen: set[float] = set()
        self.log_odds_seen: set[float] = set()
        self.reads = 0
        self.pending: collections.deque = collections.deque()

    def run(self) -> None:
        try:
            for _ in range(READS):
                self.read_once()
            while self.pending:
                self.recheck(self.pending.popleft())
        except Exception as error:  # noqa: BLE001 (reported by the test)
            self.problems.append(f"raised {error!r}")

    def read_once(self) -> None:
        self.reads += 1
        choice = self.rng.integers(3)
        if choice == 0:
            posterior = fuse([], self.occupancy)
            grid_probabilities = posterior.grid_probabilities()
            occupancy = posterior.occupancy
            value = _uniform_value(grid_probabilities)
            if value is None:
                self.problems.append("a posterior's grid_probabilities() is not uniform")
            else:
                self.probabilities_seen.add(value)
            if not np.array_equal(occupancy, grid_probabilities):
                self.problems.append("a posterior's occupancy disagrees with its own grid_probabilities()")
            self.pending.append(("posterior", posterior, _digest(grid_probabilities), _digest(occupancy)))
        elif choice == 1:
            snapshot = self.occupancy.copy()
            log_odds = snapshot.log_odds
            value = _uniform_value(log_odds)
            if value is None:
                self.problems.append("a copy's log-odds are not uniform")
            else:
                self.log_odds_seen.add(value)
            if not snapshot.observed.all() and value is not None and value != float(snapshot.prior_log_odds):
                self.problems.append("a copy's log-odds moved but not every cell is observed")
            self.pending.append(("copy", snapshot, _digest(log_odds), _digest(snapshot.observed)))
        else:
            value = _uniform_value(self.occupancy.fusion_probabilities())
            if value is None:
                self.problems.append("the grid's fusion_probabilities() is not uniform")
            else:
                self.probabilities_seen.add(value)
        while len(self.pending) > RECHECK_AFTER:
            self.recheck(self.pending.popleft())

    def recheck(self, entry: tuple) -> None:
        kind, thing, first, second = entry
        if kind == "posterior":
            if _digest(thing.grid_probabilities()) != first or _digest(thing.occupancy) != second:
                self.problems.append("a posterior changed after it was created")
        elif _digest(thing.log_odds) != first or _digest(thing.observed) != second:
            self.problems.append("a copy changed after it was taken")


def _stress(seed: int) -> tuple[list[str], int, set[float], set[float], int]:
    """Readers against a writer of whole-grid updates: (problems, reads, probabilities seen, log-odds seen, states)."""
    occupancy = OccupancyGrid(VoxelGrid((SIDE, SIDE, SIDE), 0.01), prior=0.3)
    every_cell = np.arange(occupancy.grid.num_cells, dtype=np.int64)
    fuse([], occupancy)  # compile before the threads start
    occupancy.integrate_hits(every_cell)
    real_log_odds = {float(occupancy.prior_log_odds), float(occupancy.log_odds.reshape(-1)[0])}
    readers_left = [READERS]
    readers = [_Reader(occupancy, seed * 100 + i) for i in range(READERS)]
    start = threading.Barrier(READERS + 1)

    def write() -> None:
        rng = np.random.default_rng(seed)
        start.wait()
        for _ in range(MAX_WRITER_UPDATES):
            if not readers_left[0]:
                break
            if rng.random() < 0.5:
                occupancy.integrate_hits(every_cell)
            else:
                occupancy.integrate_misses(every_cell)
            real_log_odds.add(float(occupancy.log_odds.reshape(-1)[0]))

    def read(reader: _Reader) -> None:
        start.wait()
        reader.run()
        with lock:
            readers_left[0] -= 1

    lock = threading.Lock()

    threads = [threading.Thread(target=write)] + [threading.Thread(target=read, args=(r,)) for r in readers]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    problems = [p for r in readers for p in r.problems]
    probabilities_seen = set().union(*(r.probabilities_seen for r in readers))
    log_odds_seen = set().union(*(r.log_odds_seen for r in readers))
    real_probabilities = {float(probability_from_log_odds(np.float32(v))) for v in real_log_odds}
    problems += [f"probability {v!r} is no state the writer produced" for v in probabilities_seen - real_probabilities]
    problems += [f"log-odds {v!r} is no state the writer produced" for v in log_odds_seen - real_log_odds]
    return problems, sum(r.reads for r in readers), probabilities_seen, log_odds_seen, len(real_log_odds)


@pytest.mark.parametrize("seed", [0, 1])
def test_readers_never_see_a_torn_state_while_a_writer_updates(seed, fast_switching):
    problems, reads, probabilities_seen, log_odds_seen, _ = _stress(seed)
    counts = collections.Counter(problems)
    assert not problems, f"{len(problems)} torn reads in {reads}: {dict(counts)}"
    assert reads == READERS * READS
    assert len(probabilities_seen) > 1 and len(log_odds_seen) > 1  # the readers did see the writer's states


def test_copies_pickles_and_deep_copies_work_and_are_independent():
    """A grid (which holds a lock) copies, deep-copies and pickles; each result updates on its own."""
    occupancy = OccupancyGrid(VoxelGrid((4, 4, 4), 0.1), prior=0.3)
    occupancy.integrate_hits([1, 2])
    others = [occupancy.copy(), copy.copy(occupancy), copy.deepcopy(occupancy), pickle.loads(pickle.dumps(occupancy))]
    for other in others:
        np.testing.assert_array_equal(other.log_odds, occupancy.log_odds)
        other.integrate_hits([5])
        other.integrate_misses([1])
    before = np.array(occupancy.log_odds)
    occupancy.integrate_hits([7])
    for other in others:
        assert other.log_odds.reshape(-1)[7] == occupancy.prior_log_odds
        assert other.log_odds.reshape(-1)[5] != occupancy.prior_log_odds
    np.testing.assert_array_equal(np.delete(occupancy.log_odds.reshape(-1), 7), np.delete(before.reshape(-1), 7))
