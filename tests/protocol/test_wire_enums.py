"""Every wire enum is an LCM constant (protocol/*.lcm): the firmware's name tables say the same
names in the same order, the ground station reads them from the generated LCM code, and the
channel table's C rendering agrees with the Python encoder on every message size."""

import ctypes
import importlib.util
import sys

import pytest

from aeroctl.link import load_channels, wire_const, wire_names
from aeroctl.paths import BUILD_DIR, REPO_ROOT

CORE_NAME_LEN = 24  # firmware/core/core_names.h


def _c_names(lib, symbol: str, count: int) -> list[str]:
    table = (ctypes.c_char * CORE_NAME_LEN * count).in_dll(lib, symbol)
    return [bytes(row).split(b"\0")[0].decode() for row in table]


@pytest.fixture(scope="module")
def core():
    so = BUILD_DIR / "host" / "libcore_float.so"
    if not so.exists():
        pytest.fail(f"{so} missing: make core")
    return ctypes.CDLL(str(so))


@pytest.mark.parametrize(
    "symbol,prefix,count_const",
    [
        ("safety_trip_names", "TRIP_", "TRIP_COUNT"),
        ("safety_mode_names", "STATE_", None),
        ("app_status_names", "ERRBIT_", "ERRBIT_STATUS_COUNT"),
    ],
)
def test_core_name_tables_are_the_lcm_constants(core, symbol, prefix, count_const):
    wire = wire_names("status_t", prefix)
    if prefix == "ERRBIT_":  # the status bits: positions below the condition field
        wire = {v: n for v, n in wire.items() if v < wire_const("status_t", "ERRBIT_COND_FIRST")}
    count = wire_const("status_t", count_const) if count_const else len(wire)
    assert sorted(wire) == list(range(count))
    assert _c_names(core, symbol, count) == [wire[i] for i in range(count)]


def test_wire_names_have_no_count_sentinel_and_refuse_unknown_types():
    assert wire_names("status_t", "TRIP_")[wire_const("status_t", "TRIP_HEARTBEAT")] == "heartbeat"
    assert "count" not in wire_names("status_t", "TRIP_").values()
    assert wire_names("command_t", "OP_")[wire_const("command_t", "OP_TEST_END")] == "test_end"
    with pytest.raises(Exception, match="no constant"):
        wire_const("command_t", "OP_NOT_THERE")


def _gen_channels():
    spec = importlib.util.spec_from_file_location("gen_channels", REPO_ROOT / "protocol" / "gen_channels.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["gen_channels"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_c_channel_table_sizes_match_the_python_encoder():
    gen = _gen_channels()
    version, frame, rows = gen.load()
    table = load_channels()
    assert version == table.protocol_version
    assert [(r.id, r.name, r.type_name, r.direction, r.signed) for r in rows] == [
        (c.id, c.name, c.type_name, c.direction, c.signed) for c in table
    ]
    assert [r.lcm_size for r in rows] == [c.lcm_size for c in table]


def test_generated_header_is_the_rendering_of_the_protocol_folder():
    h, c = _gen_channels().render()
    built = BUILD_DIR / "gen" / "proto" / "proto_channels.h"
    assert built.read_text() == h
    from aeroctl.link import frame_max

    assert f"#define PROTO_FRAME_MAX {frame_max(load_channels())}u" in h


def test_gen_channels_refuses_a_field_that_is_not_fixed_size(tmp_path):
    gen = _gen_channels()
    bad = tmp_path / "x_t.lcm"
    bad.write_text("package aeroctl_msgs;\nstruct x_t\n{\n    int32_t n;\n    float v[n];\n}\n")
    with pytest.raises(gen.ChannelTableError, match="not a fixed-size primitive"):
        gen.lcm_encoded_size(bad)
