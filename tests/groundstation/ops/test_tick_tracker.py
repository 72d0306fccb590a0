"""The logger's streaming tick accounting (TickTracker) agrees with tick_gaps on whole sequences
and keeps a bounded state however long the run."""

from __future__ import annotations

import numpy as np

from aeroctl.ops.logger import TickTracker, tick_gaps


def _track(ticks):
    tr = TickTracker()
    restarts = [tr.add(int(t)) for t in ticks]
    return tr, restarts


def test_tracker_matches_tick_gaps_on_random_sequences():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 400))
        steps = rng.choice([10, 10, 10, 10, 20, 30, 7, 0, -5000], size=n - 1, p=[.2, .2, .2, .2, .06, .05, .04, .03, .02])
        ticks = np.concatenate([[int(rng.integers(0, 1000))], steps]).cumsum()
        tr, restarts = _track(ticks)
        assert tr.summary() == tick_gaps(ticks)
        assert tr.summary(10) == tick_gaps(ticks, 10)
        assert sum(restarts) == tick_gaps(ticks)["restarts"]
        assert (tr.first, tr.last) == (int(ticks[0]), int(ticks[-1]))


def test_tracker_counts_a_gap_and_a_restart():
    tr, restarts = _track([0, 10, 20, 50, 60, 5, 15])
    s = tr.summary()
    assert s == {"frames": 7, "decimation_ticks": 10, "gaps": 1, "missing_frames": 2, "irregular_steps": 0,
                 "restarts": 1}
    assert restarts == [False, False, False, False, False, True, False]


def test_tracker_state_does_not_grow_with_the_run():
    tr = TickTracker()
    for t in range(0, 10_000_000, 10):
        tr.add(t)
    assert tr.frames == 1_000_000 and len(tr.steps) == 1 and tr.summary()["gaps"] == 0


def test_add_many_in_batches_equals_adding_one_tick_at_a_time():
    """The logger counts ticks a decoded batch at a time (issue 18): same summary, same
    restarts, whatever the batch boundaries."""
    rng = np.random.default_rng(5)
    for _ in range(100):
        n = int(rng.integers(1, 300))
        steps = rng.choice([1, 1, 1, 2, 5, 0, -400], size=n - 1, p=[.3, .3, .2, .08, .05, .04, .03])
        ticks = np.concatenate([[int(rng.integers(0, 50))], steps]).cumsum()
        one, restarts = _track(ticks)
        many = TickTracker()
        cuts = sorted(set(rng.integers(0, n, size=int(rng.integers(0, 5))).tolist()) | {0, n})
        got = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            got += (a + many.add_many(ticks[a:b])).tolist()
        assert many.summary() == one.summary()
        assert got == [i for i, r in enumerate(restarts) if r]
        assert (many.first, many.last, many.frames) == (one.first, one.last, one.frames)
