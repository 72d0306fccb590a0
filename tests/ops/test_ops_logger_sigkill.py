"""The logger killed with SIGKILL mid-run: what it already wrote stays readable (issue 10, item 4)."""

import signal
import time

from ops_harness import PY, Proc
from test_ops_tools import rig  # noqa: F401  (fixture: fake firmware + bridge in a private LCM net)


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
    # everything in the recording is also in the LCM log (nothing invented, order kept)
    assert set(rrd["tick"].tolist()) <= set(ticks.tolist())
