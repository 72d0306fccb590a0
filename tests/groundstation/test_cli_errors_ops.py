"""Bad input to the ops verbs: one line on stderr naming what is wrong, exit 2, no traceback,
and nothing sent or opened (keygen into a missing folder, a --duration that is not a positive
finite number, an excitation argument refused before any key or link is needed)."""

from __future__ import annotations

import random

import pytest


@pytest.fixture
def ops(cli):
    """``aeroctl.ops.cli ARGS`` in process, with no key in the environment and a private LCM
    port, so a verb that wrongly goes ahead cannot reach anybody's bus."""
    url = f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0"
    return lambda *args: cli(*args, ops=True, unset=("AEROCTL_KEY_FILE",), env={"LCM_DEFAULT_URL": url})


def assert_one_line_error(r, verb: str, *words: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"aeroctl {verb}: error:"), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_keygen_into_a_missing_folder_names_the_file_and_writes_nothing(ops, tmp_path):
    out = tmp_path / "no-such-dir" / "rig.key"
    r = ops("keygen", "--out", out)
    assert_one_line_error(r, "keygen", str(out), "No such file or directory")
    assert not out.parent.exists()


def test_keygen_onto_a_directory_is_refused_without_traceback(ops, tmp_path):
    r = ops("keygen", "--out", tmp_path)
    assert_one_line_error(r, "keygen", str(tmp_path))


@pytest.mark.parametrize("verb,extra", [("log", ["--out", "RUN"]), ("bridge", ["--port", "/dev/null"])])
@pytest.mark.parametrize("duration", ["nan", "inf", "-1", "0", "abc"])
def test_duration_must_be_positive_and_finite(ops, tmp_path, verb, extra, duration):
    extra = [str(tmp_path / "run") if a == "RUN" else a for a in extra]
    r = ops(verb, *extra, "--duration", duration)
    assert_one_line_error(r, verb, "--duration", duration)
    assert not (tmp_path / "run").exists()  # log refused before creating its run folder


@pytest.mark.parametrize(
    "args,words",
    [
        (["chirp", "--duration", "-1"], ["--duration"]),
        (["sine", "--duration", "601"], ["--duration"]),
        (["step", "--amplitude-deg", "11"], ["--amplitude-deg", "10"]),
        (["chirp", "--f0", "-1"], ["--f0"]),
        (["chirp", "--f1", "-2"], ["--f1"]),
        (["prbs", "--bit-hz", "0"], ["--bit-hz"]),
    ],
)
def test_excite_refuses_bad_arguments_before_needing_a_key(ops, args, words):
    r = ops("excite", *args)
    assert_one_line_error(r, "excite", *words)
    assert "rig key" not in r.stderr


def test_excite_good_arguments_still_reach_the_key_check(ops):
    """The early check refuses only what is wrong: valid arguments go on to need a key."""
    r = ops("excite", "chirp", "--f0", "1", "--f1", "10", "--duration", "5")
    assert_one_line_error(r, "excite", "key")
