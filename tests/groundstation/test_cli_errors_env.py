"""Usage errors that come from the environment or the link options are one line, exit 2, and
do not break verbs that never use them; `python -m aeroctl` is the console script. The verbs
run in process (the ``cli`` fixture); only the console-script test starts an interpreter."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from aeroctl.paths import REPO_ROOT


@pytest.mark.slow
def test_python_dash_m_aeroctl_is_the_cli():
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl", "--help"],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        cwd=REPO_ROOT,
        timeout=120,
    )
    assert r.returncode == 0 and "VERB" in r.stdout and "flutter" in r.stdout


def test_bad_timeout_env_breaks_only_the_verbs_that_use_it(cli):
    r = cli("flutter", "--help", env={"AEROCTL_TIMEOUT_S": "abc"})
    assert r.returncode == 0, r.stderr
    r = cli("status", env={"AEROCTL_TIMEOUT_S": "abc"})
    assert r.returncode == 2 and "AEROCTL_TIMEOUT_S" in r.stderr and r.stderr.count("\n") == 1, r.stderr


@pytest.mark.parametrize("opt", [["--timeout", "nan"], ["--timeout", "-1"], ["--retries", "-1"], ["--retries", "x"]])
def test_link_option_out_of_range_is_one_line(cli, opt):
    r = cli("status", *opt)
    assert r.returncode == 2 and opt[0] in r.stderr and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_plot_of_a_file_says_it_is_not_a_folder(cli):
    r = cli("plot", "README.md")
    assert r.returncode != 0 and "is not a folder" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("every", ["0", "65536", "x", "2.5"])
def test_telemetry_every_out_of_range_is_one_line(cli, every):
    r = cli("telemetry", "--every", every)
    assert r.returncode == 2 and "--every" in r.stderr and r.stderr.count("\n") == 1, r.stderr
