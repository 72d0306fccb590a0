"""The zero-feedback set: armed only to excite the uncontrolled wing, never above flutter."""

from aeroctl.flutter import sweep
from aeroctl.gainset import load_gainset
from aeroctl.model import load_model
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT

OPEN = REPO_ROOT / "gains" / "sets" / "openloop-1-13.toml"


def test_the_openloop_set_has_no_feedback_and_ends_at_the_models_flutter_speed():
    rig = load_model(DEFAULT_MODEL)
    gs = load_gainset(OPEN)
    assert gs.meta["model_sha256"] == rig.content_sha256
    assert all(not any(e.K) and not any(e.quantised["K"]) for e in gs.entries)
    assert any(any(v for row in e.L for v in row) for e in gs.entries)  # the observer runs
    uf = sweep(rig).flutter_speed_mps
    assert uf - 0.002 <= gs.valid_range_mps[1] <= uf
    assert gs.entry_for(uf + 0.01) is None  # the firmware refuses to arm above flutter
