"""The rig-model hash is the hash of the model's values: a comment edit in a model file keeps
every gain set designed from it valid (and the firmware's rendered rig hash the same), a value
edit makes them stale; ``aeroctl rehash`` rewrites a set's recorded hash only once the model's
values are shown unchanged."""

from __future__ import annotations

import re

import pytest

from aeroctl.errors import UserError
from aeroctl.gainset import load_gainset, write_gainset
from aeroctl.model import load_model
from aeroctl.modelhash import legacy_bytes_sha256
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.rehash import rehash_gainset
from aeroctl.rigcodegen import render_header, render_text

COMMITTED = sorted(GAIN_SETS_DIR.glob("*.toml"))
PAPER = GAIN_SETS_DIR / "paper-19p06.toml"


def _comment_edit(text: str) -> str:
    """The model text with its comments rewritten, a blank line and a trailing comment added."""
    out = [("# " + ln[1:].upper()) if ln.startswith("#") else ln for ln in text.splitlines()]
    return "\n\n# a note added later\n".join(["\n".join(out[:3]), "\n".join(out[3:])]) + "  # end\n"


def _value_edit(text: str) -> str:
    new, n = re.subn(
        r"(?m)^(plunge_damping_kg_per_s\s*=\s*)([0-9.eE+-]+)",
        lambda m: f"{m.group(1)}{float(m.group(2)) * 1.01!r}",
        text,
    )
    assert n == 1
    return new


def _rig_hash_line(txt: str) -> str:
    return next(ln for ln in txt.splitlines() if ln.startswith("model_sha256 = "))


def test_every_committed_set_records_the_values_hash_of_its_model():
    assert COMMITTED
    for p in COMMITTED:
        gs = load_gainset(p)
        assert gs.meta["model_file"] == "gains/models/nata-1997.toml", p
        assert gs.meta["model_sha256"] == load_model(DEFAULT_MODEL).content_sha256, p
        # the bytes hash (what sets recorded before) is not it
        assert gs.meta["model_sha256"] != legacy_bytes_sha256(DEFAULT_MODEL.read_bytes())


def test_a_comment_edit_keeps_sets_valid_and_a_value_edit_makes_them_stale(tmp_path):
    text = DEFAULT_MODEL.read_text()
    comment, value = tmp_path / "comment.toml", tmp_path / "value.toml"
    comment.write_text(_comment_edit(text))
    value.write_text(_value_edit(text))
    assert comment.read_bytes() != DEFAULT_MODEL.read_bytes()
    want = {load_gainset(p).meta["model_sha256"] for p in COMMITTED}
    assert len(want) == 1
    (recorded,) = want
    assert load_model(comment).content_sha256 == recorded
    assert load_model(value).content_sha256 != recorded
    # build-time rendering (rig_config.h / .txt, what status_t reports) follows the same rule
    base = render_text(DEFAULT_MODEL)
    assert _rig_hash_line(base) == f"model_sha256 = {recorded}"
    assert _rig_hash_line(render_text(comment)) == _rig_hash_line(base)
    assert _rig_hash_line(render_text(value)) != _rig_hash_line(base)
    assert f'AEROCTL_RIG_MODEL_SHA256 "{recorded}"' in render_header(comment)


def _legacy_set(folder, model):
    """A copy of the paper set designed with ``model``, recording its bytes hash (the old rule)."""
    import tomllib

    folder.mkdir(exist_ok=True)
    doc = tomllib.loads(PAPER.read_text())
    doc.pop("hash")
    doc["meta"]["model_file"] = str(model)
    doc["meta"]["model_sha256"] = legacy_bytes_sha256(model.read_bytes())
    return write_gainset(doc, folder / "legacy.toml")


def test_rehash_rewrites_a_legacy_set_only_when_the_values_are_unchanged(tmp_path, cli):
    model = tmp_path / "rig.toml"
    text = DEFAULT_MODEL.read_text()
    model.write_text(text)
    old = model.read_bytes()
    legacy = _legacy_set(tmp_path, model)
    assert load_gainset(legacy).meta["model_sha256"] != load_model(model).content_sha256
    # the model unchanged: the set's hash is the file's bytes hash, rewritten to the values hash
    r = cli("rehash", "--gains", legacy, "--check")
    assert r.returncode == 1 and "would become" in r.stdout, r
    assert load_gainset(legacy).meta["model_sha256"] == legacy_bytes_sha256(old)
    r = cli("rehash", "--gains", legacy)
    assert r.returncode == 0 and "model values unchanged" in r.stdout, r
    gs = load_gainset(legacy)  # the content hash was recomputed: it loads
    assert gs.meta["model_sha256"] == load_model(model).content_sha256
    assert cli("rehash", "--gains", legacy, "--check").returncode == 0

    # the model's comments edited after the design: checked against the file as it was (--was)
    legacy = _legacy_set(tmp_path / "b", model)
    was = tmp_path / "was.toml"
    was.write_bytes(old)
    model.write_text(_comment_edit(text))
    r = cli("rehash", "--gains", legacy)
    assert r.returncode == 2 and "--was" in r.stderr and "Traceback" not in r.stderr, r
    r = cli("rehash", "--gains", legacy, "--was", was)
    assert r.returncode == 0, r
    assert load_gainset(legacy).meta["model_sha256"] == load_model(model).content_sha256

    # a value edited after the design: refused, the set left as it was
    model.write_bytes(old)
    legacy = _legacy_set(tmp_path / "c", model)
    before = legacy.read_bytes()
    model.write_text(_value_edit(text))
    r = cli("rehash", "--gains", legacy, "--was", was)
    assert r.returncode == 2 and "design it again" in r.stderr, r
    assert len(r.stderr.strip().splitlines()) == 1
    assert legacy.read_bytes() == before
    with pytest.raises(UserError, match="cannot be checked"):
        rehash_gainset(legacy)
