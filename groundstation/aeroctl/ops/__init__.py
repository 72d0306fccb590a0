"""Ground-station operations over the link: the serial<->LCM bridge, signed requests that
wait for their acknowledgement (upload, arm, disarm, airspeed, excite, save, status), the
telemetry logger and plots of a recorded run.

Public API::

    from aeroctl.ops.bus import lcm_url, open_lcm
    from aeroctl.ops.client import Client, LcmEndpoint, PortEndpoint, Refused, ack_reason
    from aeroctl.ops.upload import upload_gainset, gain_entry_messages
    from aeroctl.ops.bridge import Bridge
    from aeroctl.ops.logger import TelemetryLogger, tick_gaps
    from aeroctl.ops.runlog import load_recorded_run

See groundstation/README.md (three-terminal workflow) and protocol/framing.md ("Signed
messages on the LCM bus").
"""
