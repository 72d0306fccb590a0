"""Fixtures of the protocol tests: the C test driver (built by `make test` under ASan/UBSan)."""

import subprocess
from pathlib import Path

import pytest

from aeroctl.paths import BUILD_DIR

PROTO_TOOL = BUILD_DIR / "protocol" / "proto_tool"


class ProtoTool:
    """Runs build/protocol/proto_tool; any sanitizer report makes it exit non-zero."""

    def __init__(self, path: Path):
        self.path = path

    def run(self, args, data: bytes) -> str:
        res = subprocess.run([str(self.path), *args], input=data, capture_output=True)
        assert res.returncode == 0, res.stderr.decode(errors="replace")[-3000:]
        return res.stdout.decode()

    def decode(self, direction: str, key: bytes | None, stream: bytes, chunk: int = 4096):
        """Returns (list of (channel_id, lcm_bytes), counters dict)."""
        out = self.run(["decode", direction, key.hex() if key else "-", str(chunk)], stream)
        msgs, counts = [], {}
        for line in out.splitlines():
            parts = line.split()
            if parts[0] == "MSG":
                msgs.append((int(parts[1]), bytes.fromhex(parts[2])))
            elif parts[0] == "ERR":
                counts[parts[1]] = int(parts[2])
            elif parts[0] == "OK":
                counts["frames_ok"] = int(parts[1])
            elif parts[0] == "LAST_COUNTER":
                counts["last_counter"] = int(parts[1])
        return msgs, counts

    def encode(self, key: bytes | None, rows) -> list[str]:
        """rows: (channel_id, counter, lcm_bytes); returns one line per row (frame hex or error)."""
        text = "".join(f"{cid} {cnt or 0} {lcm.hex()}\n" for cid, cnt, lcm in rows)
        return self.run(["encode", key.hex() if key else "-"], text.encode()).splitlines()


@pytest.fixture(scope="session")
def proto_tool() -> ProtoTool:
    if not PROTO_TOOL.exists():
        pytest.fail(f"{PROTO_TOOL} missing: run 'make test' (it builds the C test driver)")
    return ProtoTool(PROTO_TOOL)
