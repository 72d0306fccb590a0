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
        steps = rng.choice(
            [10, 10, 10, 10, 20, 30, 7, 0, -5000], size=n - 1, p=[0.2, 0.2, 0.2, 0.2, 0.06, 0.05, 0.04, 0.03, 0.02]
        )
        ticks = np.concatenate([[int(rng.integers(0, 1000))], steps]).cumsum()
        tr, restarts = _track(ticks)
        assert tr.summary() == tick_gaps(ticks)
        assert tr.summary(10) == tick_gaps(ticks, 10)
        assert sum(restarts) == tick_gaps(ticks)["restarts"]
        assert (tr.first, tr.last) == (int(ticks[0]), int(ticks[-1]))


def test_tracker_counts_a_gap_and_a_restart():
    tr, restarts = _track([0, 10, 20, 50, 60, 5, 15])
    s = tr.summary()
    assert s == {
        "frames": 7,
        "decimation_ticks": 10,
        "gaps": 1,
        "missing_frames": 2,
        "irregular_steps": 0,
        "restarts": 1,
    }
    assert restarts == [False, False, False, False, False, True, False]


def test_tracker_state_does_not_grow_with_the_run():
    tr = TickTracker()
    for t in range(0, 10_000_000, 10):
        tr.add(t)
    assert tr.frames == 1_000_000 and len(tr.steps) == 1 and tr.summary()["gaps"] == 0


def test_add_many_in_batches_equals_adding_one_tick_at_a_time():
    """The logger counts ticks a decoded batch at a time: same summary, same
    restarts, whatever the batch boundaries."""
    rng = np.random.default_rng(5)
    for _ in range(100):
        n = int(rng.integers(1, 300))
        steps = rng.choice([1, 1, 1, 2, 5, 0, -400], size=n - 1, p=[0.3, 0.3, 0.2, 0.08, 0.05, 0.04, 0.03])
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


def _firmware_frames(n_ticks, every, lost=()):
    """The ticks the firmware sends telemetry on (app.c): every `decimation` ticks, and on the
    tick a SET_DECIMATION arrives (its countdown restarts there). ``every`` maps a command's
    tick to its N; ``lost`` are frames the link dropped."""
    out, dec, countdown = [], 10, 0
    for k in range(n_ticks):
        if k in every:
            dec, countdown = every[k], 0
        if countdown == 0:
            countdown = dec
            if k not in lost:
                out.append(k)
        countdown -= 1
    return np.asarray(out, dtype=np.int64)


def test_telemetry_every_n_is_not_counted_as_gaps():
    # 10 (the default) for 5 s, --every 20 for 4 s: the steps of 20 are the new rate; the old
    # summary took the most common step (10) as the rate and counted each as a lost frame
    ticks = _firmware_frames(9000, {5003: 20})
    g = tick_gaps(ticks)
    assert g == {
        "frames": len(ticks),
        "decimation_ticks": 20,
        "gaps": 0,
        "missing_frames": 0,
        "irregular_steps": 0,
        "restarts": 0,
    }, g
    # and back and forth, faster and slower, at ticks on and off the rate's grid
    ticks = _firmware_frames(20000, {1000: 20, 4007: 1, 6000: 5, 9001: 37, 15000: 2})
    assert tick_gaps(ticks)["gaps"] == 0 and tick_gaps(ticks)["irregular_steps"] == 0
    assert tick_gaps(ticks)["decimation_ticks"] == 2


def test_lost_frames_are_counted_at_the_rate_in_force():
    ticks = _firmware_frames(
        20000, {1000: 20, 4007: 1, 6000: 5, 9001: 37}, lost={500, 2020, 2040, 5000, 7000, 7005, 7010, 9001 + 37 * 80}
    )
    g = tick_gaps(ticks)
    # at 10: one; at 20: two in a row; at 1: one; at 5: three in a row; at 37: one
    assert (g["gaps"], g["missing_frames"], g["irregular_steps"]) == (5, 8, 0), g
    tr = TickTracker()
    for a in range(0, len(ticks), 333):
        tr.add_many(ticks[a : a + 333])
    assert tr.summary() == g
