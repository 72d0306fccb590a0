"""Where things are: the repository root, the build folder, default rig model and gain sets.

The package is installed editable from ``groundstation/``, so the repository root is two
levels above this file. Every default path is absolute, so the CLI works from any folder.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
BUILD_DIR = REPO_ROOT / "build"
GEN_DIR = BUILD_DIR / "gen"
DEFAULT_MODEL = REPO_ROOT / "gains" / "models" / "nata-1997.toml"
GAIN_SETS_DIR = REPO_ROOT / "gains" / "sets"
