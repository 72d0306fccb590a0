"""The rig header the STM32 build compiles: valid C, from the model file, deterministic."""

import re
import subprocess

from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT
from aeroctl.rigcodegen import render_header, render_text


def test_rig_header_compiles_and_carries_the_model_values(tmp_path):
    hdr = tmp_path / "rig_config.h"
    hdr.write_text(render_header(DEFAULT_MODEL))
    src = tmp_path / "t.c"
    src.write_text(
        '#include "app.h"\n#include "rig_config.h"\n'
        "_Static_assert(sizeof app_rig_config.model_name == 32, \"name\");\n"
        "int main(void) { return app_rig_config.pitch_counts_per_rev == 10000.0f &&\n"
        "                  app_rig_config.servo_pulse_us_per_deg == 10.0f ? 0 : 1; }\n"
    )
    inc = [
        "-I",
        str(REPO_ROOT / "firmware" / "core"),
        "-I",
        str(tmp_path),
        "-I",
        str(REPO_ROOT / "build" / "gen" / "lcm_c"),
        "-I",
        str(REPO_ROOT / "build" / "gen" / "proto"),
    ]
    exe = tmp_path / "t"
    r = subprocess.run(
        ["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", *inc, str(src), "-o", str(exe)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert subprocess.run([str(exe)]).returncode == 0


def test_rig_files_are_deterministic():
    assert render_header(DEFAULT_MODEL) == render_header(DEFAULT_MODEL)
    assert render_text(DEFAULT_MODEL) == render_text(DEFAULT_MODEL)
    assert not re.search(r"\d{4}-\d{2}-\d{2}|\d{2}:\d{2}:\d{2}", render_header(DEFAULT_MODEL))  # no timestamp
