"""The arrows of the README's architecture section: protocol/ depends on nothing of the
repository, firmware/core on protocol only, and neither hostsim/ nor the ground station
reaches into firmware/ (they talk to the firmware through the protocol)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def _includes(folder: str) -> dict[str, set[str]]:
    out = {}
    for p in sorted((ROOT / folder).rglob("*")):
        if p.suffix in (".c", ".h", ".cpp", ".hpp"):
            out[str(p.relative_to(ROOT))] = set(INCLUDE.findall(p.read_text()))
    return out


def _headers(*folders: str) -> set[str]:
    return {p.name for f in folders for p in (ROOT / f).rglob("*.h*")}


GENERATED = re.compile(r"^(aeroctl_msgs_\w+\.h|proto_channels\.h|lcm_coretypes\.h|rig_config\.h|gains_\w+\.h)$")


@pytest.mark.parametrize(
    "folder,allowed",
    [
        ("protocol/c", ("protocol/c",)),
        ("firmware/core", ("firmware/core", "protocol/c")),
        ("hostsim", ("hostsim",)),
        ("hostsim/server", ("hostsim", "protocol/c")),
    ],
)
def test_c_includes_follow_the_arrows(folder, allowed):
    ok = _headers(*allowed)
    for path, incs in _includes(folder).items():
        if folder == "hostsim" and path.startswith("hostsim/server/"):
            continue
        bad = sorted(i for i in incs if Path(i).name not in ok and not GENERATED.match(Path(i).name))
        assert not bad, f"{path} includes {bad}, outside {allowed}"


def test_protocol_c_has_no_header_that_firmware_core_has():
    core = {p.name for p in (ROOT / "firmware" / "core").glob("*")}
    assert not core & {p.name for p in (ROOT / "protocol" / "c").glob("*")}


def test_plant_server_and_protocol_build_rules_name_no_firmware_file():
    for mk in ("mk/protocol.mk", "mk/qemu.mk"):
        text = (ROOT / mk).read_text()
        rules = [ln for ln in text.splitlines() if "plant_server" in ln or mk.endswith("protocol.mk")]
        assert not [ln for ln in rules if "firmware/" in ln and not ln.lstrip().startswith("#")], mk


def test_ground_station_and_hostsim_read_no_file_under_firmware():
    pat = re.compile(r"""["']firmware["']\s*[,/)]|["']firmware/""")
    for folder in ("groundstation/aeroctl", "hostsim"):
        for p in (ROOT / folder).rglob("*"):
            if p.suffix not in (".py", ".c", ".cpp", ".hpp", ".h"):
                continue
            code = "\n".join(
                ln for ln in p.read_text().splitlines() if not ln.lstrip().startswith(("#", "//", "*", "/*"))
            )
            code = re.sub(r'"""(.*?)"""', "", code, flags=re.S)
            # `make firmware` (a make target, not a path) is how tools build the board image
            code = code.replace('"firmware", "plant-server"', "")
            assert not pat.search(code), f"{p.relative_to(ROOT)} reads a path under firmware/"


def test_protocol_generator_uses_the_standard_library_only():
    src = (ROOT / "protocol" / "gen_channels.py").read_text()
    mods = set(re.findall(r"^\s*(?:from|import)\s+(\w+)", src, re.M))
    assert mods <= {"__future__", "hashlib", "re", "sys", "tomllib", "dataclasses", "pathlib"}, mods
