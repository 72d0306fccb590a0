"""The policy table (gains/policy.toml): checked on load, rendered with the rig model into the
firmware's rig parameters for every board, and what the ground station's pre-checks use."""

import re
import subprocess

import pytest

from aeroctl.errors import UserError
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT
from aeroctl.policy import POLICY_FILE, UNITS, load_policy, parse_policy
from aeroctl.rigcodegen import render_header, render_text

TEXT = POLICY_FILE.read_text()


def _edit(param: str, key: str, value: str) -> str:
    """The policy text with one key of one parameter replaced."""
    block = re.search(rf"\[param\.{param}\]\n(.*?)(?=\n\[|\Z)", TEXT, re.S)
    body = re.sub(rf"^{key} = .*$", f"{key} = {value}", block.group(1), flags=re.M)
    return TEXT[: block.start(1)] + body + TEXT[block.end(1) :]


def test_every_parameter_has_value_unit_range_and_doc():
    pol = load_policy()
    assert list(pol) == list(UNITS)
    assert pol["airspeed_max_m_s"] == 60.0 and pol["excite_max_amplitude_deg"] == 10.0


@pytest.mark.parametrize(
    "param,key,value,msg",
    [
        ("airspeed_max_m_s", "value", "90.0", r"airspeed_max_m_s\]: value 90.0 is outside \[1.0, 80.0\] m/s"),
        ("heartbeat_timeout_s", "unit", '"ms"', r"heartbeat_timeout_s\]: unit must be 's'"),
        ("overrun_limit_periods", "value", "2.5", "whole number of periods"),
        ("pitch_margin_deg", "value", "nan", "finite number"),
        ("gain_blend_s", "min", "0.0", "need 0 < min <= max"),
    ],
)
def test_bad_values_are_refused_naming_the_parameter(param, key, value, msg):
    with pytest.raises(UserError, match=msg):
        parse_policy(_edit(param, key, value), "p.toml")


def test_unknown_and_missing_parameters_are_refused():
    with pytest.raises(UserError, match="unknown parameter 'tea_time_s'"):
        parse_policy(TEXT + '\n[param.tea_time_s]\nvalue = 1.0\nunit = "s"\nmin = 1.0\nmax = 2.0\ndoc = "x"\n')
    cut = re.sub(r"\[param\.gain_blend_s\]\n.*?(?=\n\[)", "", TEXT, flags=re.S)
    with pytest.raises(UserError, match=r"\[param.gain_blend_s\] missing"):
        parse_policy(cut)
    with pytest.raises(UserError, match="format must be"):
        parse_policy(TEXT.replace("aeroctl-policy-1", "aeroctl-policy-9"))


def test_rendered_rig_parameters_carry_the_policy_and_the_model_hash(tmp_path):
    from aeroctl.modelhash import model_sha256

    pol = tmp_path / "policy.toml"
    pol.write_text(_edit("airspeed_max_m_s", "value", "42.5"))
    text = render_text(DEFAULT_MODEL, pol)
    assert "airspeed_max_m_s = 42.5\n" in text
    assert f"model_sha256 = {model_sha256(DEFAULT_MODEL.read_text())}\n" in text
    assert ".airspeed_max_m_s = 42.5f," in render_header(DEFAULT_MODEL, pol)


def test_every_board_drives_the_rig_servo(tmp_path):
    """board_config_from_rig() (what the host boards and the STM32 main call) sets neutral and
    output limits from the rig: 1500 us +- (32 + 1) deg at 10 us/deg for nata-1997."""
    (tmp_path / "rig_config.h").write_text(render_header(DEFAULT_MODEL))
    src = tmp_path / "t.c"
    src.write_text(
        '#include "board_rig.h"\n#include "rig_config.h"\n'
        "int main(void) {\n"
        "    const board_config_t base = BOARD_CONFIG_DEFAULT;\n"
        "    board_config_t c;\n"
        "    board_config_from_rig(&c, &base, &app_rig_config, 1000u, 0.0f);\n"
        "    return !(c.pulse_neutral_ns == 1500000u && c.pulse_min_ns == 1170000u &&\n"
        "             c.pulse_max_ns == 1830000u && c.pwm_frame_hz == 50u &&\n"
        "             c.link_baud == base.link_baud);\n}\n"
    )
    inc = [
        f"-I{p}"
        for p in (
            REPO_ROOT / "firmware" / "core",
            REPO_ROOT / "firmware" / "board",
            REPO_ROOT / "protocol" / "c",
            tmp_path,
        )
    ]
    exe = tmp_path / "t"
    r = subprocess.run(
        [
            "gcc",
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Werror",
            *inc,
            str(src),
            str(REPO_ROOT / "firmware" / "board" / "board_rig.c"),
            "-lm",
            "-o",
            str(exe),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert subprocess.run([str(exe)]).returncode == 0
    for main in ("stm32f4/main.c", "host/main_fw.c", "host/main_sim.c"):
        assert "board_config_from_rig(" in (REPO_ROOT / "firmware" / "board" / main).read_text(), main


def test_ground_station_prechecks_use_the_policy():
    from aeroctl.verbs.excite import MAX_AMPLITUDE_DEG

    assert MAX_AMPLITUDE_DEG == load_policy()["excite_max_amplitude_deg"]


def test_airspeed_above_the_policy_cap_is_refused_before_sending(capsys):
    from aeroctl.cli import main

    assert main(["airspeed", "61"]) == 2
    err = capsys.readouterr().err
    assert "airspeed must be in [0, 60] m/s" in err and len(err.strip().splitlines()) == 1
