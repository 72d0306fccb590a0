"""Objects that subscribe an LCM to their own methods let go of it when closed. lcm-python's
subscriptions are invisible to Python's cycle collector, so without this each one keeps six
descriptors for good, and a process that makes one per request (an operator's script, the link
soak's status polls) crashes once LCM's select() sees a descriptor past 1024."""

from __future__ import annotations

import os
import random

from aeroctl.ops import bridge as br
from aeroctl.ops import logger as lg
from aeroctl.ops.client import LcmEndpoint


def _fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _url() -> str:
    return f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0"


def test_an_lcm_endpoint_closed_frees_its_descriptors():
    LcmEndpoint(_url()).close()  # imports and one-time set-up out of the count
    before = _fds()
    for _ in range(40):
        ep = LcmEndpoint(_url())
        assert ep.poll(0.001) == []
        ep.close()
        del ep
    assert _fds() <= before + 2  # without close: 6 per endpoint, 240 here


def test_a_logger_on_lcm_python_frees_its_bus_when_closed_or_run(tmp_path):
    lg.TelemetryLogger(tmp_path / "warm", _url(), progress=False, receiver="lcm").close()
    before = _fds()
    for i in range(15):
        L = lg.TelemetryLogger(tmp_path / f"r{i}", _url(), progress=False, receiver="lcm")
        if i % 2:
            L.close()
        else:
            L.request_stop()
            L.run()
        del L
    assert _fds() <= before + 2


def test_a_bridge_frees_its_subscription_bus_when_it_stops(tmp_path):
    def one():
        b = br.Bridge(str(tmp_path / "no-such-port"), url=_url(), key=None, log=lambda s: None)
        b.stop.set()
        b.run(duration_s=0.0)

    one()
    before = _fds()
    for _ in range(10):
        one()
    assert _fds() <= before + 8  # the bridge's publishing bus goes with the object (no cycle)
