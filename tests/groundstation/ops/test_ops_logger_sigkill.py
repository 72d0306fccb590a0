"""The logger killed with SIGKILL mid-run: what it already wrote stays readable."""

import signal
import time

import pytest
from ops_harness import PY, Proc
from test_ops_tools import rig  # noqa: F401  (fixture: fake firmware + bridge in a private LCM net)

pytestmark = pytest.mark.realtime


# A logger killed mid-write never writes the rrd's footer; rerun says so and reads the file by a
# whole-file scan, which is the behaviour this test relies on.
@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_logger_killed_with_sigkill_leaves_readable_recordings(rig):  # noqa: F811
    from aeroctl.ops.runlog import load_recorded_run

    net, d = rig["net"], rig["d"]
    run = d / "run"
    lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", run], d / "log.log")
    rig["procs"].append(lg)
    lg.wait_for(r"log: +\d")
    time.sleep(2.0)
    assert lg.stop(sig=signal.SIGKILL) == -signal.SIGKILL
    lcm = load_recorded_run(run, "lcm")
    assert len(lcm) > 20, "the LCM log lost what it had received"
    ticks = lcm["tick"]
    assert (ticks[1:] > ticks[:-1]).all()
    rrd = load_recorded_run(run, "rrd")
    assert len(rrd) > 0, "the rerun recording is unreadable after SIGKILL"
    # Each file flushes on its own, so either may hold a few more frames than the other when
    # the logger dies; each must be a gap-free run of what arrived, and they must overlap.
    from aeroctl.ops.logger import tick_gaps

    for rec in (lcm, rrd):
        assert tick_gaps(rec["tick"])["gaps"] == 0
    common = set(rrd["tick"].tolist()) & set(ticks.tolist())
    assert len(common) >= 0.8 * min(len(rrd), len(lcm))
