"""Shared by the hostsim tests and their fixtures (a module of its own: a test importing
``conftest`` by name gets whichever conftest was imported first): the rig model file, the
reference matrices and modified copies of the model."""

import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "hostsim" / "python"))
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
REFERENCE = REPO / "tests" / "data" / "ss_nata1997_u19p06.json"


def write_model(tmp_path, name="rig.toml", drop=(), **values):
    """Copy the default model file with `key = value` lines replaced (values as TOML text or
    numbers) and the keys in `drop` removed; return its path."""
    text = MODEL.read_text()
    for key, value in values.items():
        pat = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M)
        assert pat.search(text), f"no key {key} in the model file"
        text = pat.sub(f"{key} = {value!r}" if not isinstance(value, str) else f"{key} = {value}", text, count=1)
    for key in drop:
        pat = re.compile(rf"^{re.escape(key)}\s*=.*\n", re.M)
        assert pat.search(text), f"no key {key} in the model file"
        text = pat.sub("", text, count=1)
    path = tmp_path / name
    path.write_text(text)
    return path
