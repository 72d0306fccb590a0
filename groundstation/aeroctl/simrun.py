"""Scenarios on the host-in-the-loop runner: the firmware's host build against hostsim.

A :class:`Scenario` says what the tunnel and the operator do (airspeed, initial condition,
gains, arming, faults) and how the plant is simulated (nonlinear cam, friction, servo frame
rate, sub-steps). :func:`run_scenario` writes the gain set in the runner's binary form, runs
``build/host/aeroctl-sim`` (building it first if needed), reads the run file back and returns
it with its verdict (:func:`aeroctl.analysis.classify`).

Scenario files are TOML with the same keys as :class:`Scenario`'s fields, e.g.::

    name = "paper-16"
    speed_mps = 16.0
    ic_h_m = 0.01
    duration_s = 10.0
    gains = "gains/sets/paper-19p06.toml"      # relative to the repository or the file
    [faults]
    glitch = [{channel = "alpha", t_s = 2.0, jump_counts = 400, ticks = 0}]
    [expect]
    verdict = "tripped"
    trip_reason = "enc_glitch"
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from .analysis import classify
from .errors import UserError
from .gainset import GainSet, load_gainset
from .paths import BUILD_DIR, DEFAULT_MODEL, GAIN_SETS_DIR, REPO_ROOT
from .runfile import Run, read_run

RUNNERS = {"float": BUILD_DIR / "host" / "aeroctl-sim", "fixed": BUILD_DIR / "host" / "aeroctl-sim-fixed"}
PAPER_GAINS = GAIN_SETS_DIR / "paper-19p06.toml"
SCHEDULE_GAINS = GAIN_SETS_DIR / "schedule-servo-1-37.toml"  # the set the firmware flies


# The runner form of a gain set (firmware/board/host/gainfile.h): the runner reads it without a
# TOML parse; the same numbers, checked there as the TOML's are.
RUNNER_GAINS_MAGIC = b"\x89AGSRUN\n"
RUNNER_GAINS_VERSION = 1


def runner_gains_bytes(data: bytes, where: str = "gain set") -> bytes:
    """The runner form of a gain-set file's bytes ``data`` (gainfile.h's layout).

    The set hash it carries is the SHA-256 of ``data``; the numbers are ``data``'s, parsed
    as TOML (doubles, the quantised copies and formats as int32).

    Parameters
    ----------
    data : bytes
        The gain-set file, byte for byte.
    where : str
        The file's name for messages.

    Returns
    -------
    bytes
        The runner form; a :class:`UserError` when ``data`` is not a gain set it can hold.
    """
    import struct
    import tomllib
    import zlib

    try:
        doc = tomllib.loads(data.decode())
        meta = doc["meta"]
        name = meta["name"].encode()
        n = meta["n_states"]
        entries = doc["entry"]
        if not (isinstance(n, int) and 1 <= n <= 16) or not 1 <= len(name) <= 31 or b"\0" in name:
            raise ValueError("n_states or name out of range")

        def num(v):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{v!r} is not a number")
            return float(v)

        def flat(m):
            return [x for row in m for x in row] if m and isinstance(m[0], list) else list(m)

        body = [struct.pack("<IId", n, len(entries), num(meta["tick_hz"]))]
        for e in entries:
            body.append(
                struct.pack("<3d", *(num(e[k]) for k in ("airspeed_lo_mps", "airspeed_hi_mps", "design_airspeed_mps")))
            )
            body.append(struct.pack("<8i", *(e["q"][k] for k in ("phi", "gamma", "l", "c", "k", "x", "y", "u"))))
            mats = [flat(e[k]) for k in ("Phi", "Gamma", "L", "C", "K")]
            quant = [flat(e["quantised"][k]) for k in ("Phi", "Gamma", "L", "C", "K")]
            body.append(struct.pack(f"<{sum(map(len, mats))}d", *(num(x) for m in mats for x in m)))
            body.append(struct.pack(f"<{sum(map(len, quant))}i", *(x for m in quant for x in m)))
    except (
        UnicodeDecodeError,
        tomllib.TOMLDecodeError,
        KeyError,
        TypeError,
        AttributeError,
        ValueError,
        IndexError,
        struct.error,
    ) as exc:
        raise UserError(f"{where}: cannot write the runner form: {exc}") from None
    head = RUNNER_GAINS_MAGIC + struct.pack("<I", RUNNER_GAINS_VERSION)
    rest = hashlib.sha256(data).digest() + name.ljust(32, b"\0") + b"".join(body)
    total = len(head) + 4 + len(rest) + 4
    out = head + struct.pack("<I", total) + rest
    return out + struct.pack("<I", zlib.crc32(out))


def write_runner_gains(gs: GainSet, path: str | Path) -> Path:
    """The gain set for the runner, in its runner form (:func:`runner_gains_bytes`).

    Written from ``gs``'s file, byte for byte what was hashed (its SHA-256 is the set hash
    the runner's firmware reports, as after an upload); the runner reads it without a TOML
    parse (the ordinary file works too, at the cost of the parse).

    Parameters
    ----------
    gs : GainSet
        The loaded set (its ``source`` file is read).
    path : str or Path
        Where to write it.

    Returns
    -------
    Path
        ``path``; a :class:`UserError` when the file changed since it was loaded.
    """
    p = Path(path)
    p.write_bytes(runner_gains_bytes(gainset_bytes(gs), f"gain set {gs.source}"))
    return p


def gainset_bytes(gs: GainSet) -> bytes:
    """``gs``'s file as it was hashed.

    Parameters
    ----------
    gs : GainSet
        The loaded set.

    Returns
    -------
    bytes
        The bytes whose SHA-256 is ``gs.file_sha256``; a :class:`UserError` when the file
        changed since it was loaded.
    """
    try:
        data = Path(gs.source).read_text().encode()
    except OSError as exc:
        raise UserError(f"gain set {gs.source}: {exc.strerror}") from None
    if hashlib.sha256(data).hexdigest() != gs.file_sha256:
        raise UserError(f"gain set {gs.source} changed since it was loaded")
    return data


# The runner form of a rig model (hostsim/src/rig_model.hpp): its numbers by "table.key".
RUNNER_MODEL_MAGIC = b"\x89AGMRUN\n"
RUNNER_MODEL_VERSION = 1


def runner_model_bytes(data: bytes, where: str = "model file") -> bytes:
    """The runner form of a model file's bytes ``data`` (rig_model.hpp's layout).

    Every key of every top-level table: a number (kind 0), an array of numbers (kind 1) or
    anything else (kind 2, no values), named ``table.key``; the numbers as doubles.

    Parameters
    ----------
    data : bytes
        The model file (TOML).
    where : str
        The file's name for messages.

    Returns
    -------
    bytes
        The runner form; a :class:`UserError` when ``data`` is not TOML.
    """
    import struct
    import tomllib
    import zlib

    def is_num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    try:
        doc = tomllib.loads(data.decode())
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{where}: {exc}") from None
    items = []
    for table, keys in doc.items():
        if not isinstance(keys, dict):
            continue
        for key, v in keys.items():
            name = f"{table}.{key}".encode()
            if len(name) > 255:
                raise UserError(f"{where}: key [{table}] {key}: name longer than 255 bytes")
            if is_num(v):
                kind, vals = 0, [float(v)]
            elif isinstance(v, list) and all(is_num(x) for x in v):
                kind, vals = 1, [float(x) for x in v]
            else:
                kind, vals = 2, []
            items.append(struct.pack("<BB", kind, len(name)) + name + struct.pack(f"<I{len(vals)}d", len(vals), *vals))
    body = struct.pack("<I", len(items)) + b"".join(items)
    head = RUNNER_MODEL_MAGIC + struct.pack("<I", RUNNER_MODEL_VERSION)
    out = head + struct.pack("<I", len(head) + 4 + len(body) + 4) + body
    return out + struct.pack("<I", zlib.crc32(out))


def write_runner_model(model: str | Path, path: str | Path) -> Path:
    """The model file for the runner, in its runner form (:func:`runner_model_bytes`).

    Parameters
    ----------
    model : str or Path
        The model file (TOML), validated by :func:`aeroctl.model.load_model` first.
    path : str or Path
        Where to write it.

    Returns
    -------
    Path
        ``path``.
    """
    try:
        data = Path(model).read_bytes()
    except OSError as exc:
        raise UserError(f"model file {model}: {exc.strerror}") from None
    p = Path(path)
    p.write_bytes(runner_model_bytes(data, f"model file {model}"))
    return p


@dataclass
class Scenario:
    """One run of the rig. Times in seconds from the release of the wing, speeds in m/s."""

    name: str = "run"
    model: str = str(DEFAULT_MODEL)
    gains: str | None = str(PAPER_GAINS)
    open_loop: bool = False
    speed_mps: float | None = None
    profile: list = field(default_factory=list)  # [[t_s, U_mps], ...]
    profile_steps: bool = False
    ic_h_m: float = 0.0
    ic_alpha_rad: float = 0.0
    duration_s: float = 10.0
    tick_hz: float = 1000.0
    substeps: int = 1
    servo_hz: float | None = None
    cam: str = "linear"
    friction: str = "coulomb"
    hard_stops: bool = True
    numeric: str = "float"
    noise_counts: tuple = (0.0, 0.0)
    seed: int = 1
    faults: dict = field(default_factory=dict)
    excite: list = field(default_factory=list)  # [{kind, t_s, duration_s, amplitude_rad, ...}]
    expect: dict = field(default_factory=dict)
    # arming (the paper's experiments): None = arm on release (B: the firmware arms itself on
    # the first tick the wing moves after the hold); a time [s] = a plain ARM then (A: > 0,
    # into the free motion; C: <= 0, armed before a push or impulse)
    arm_at_s: float | None = None
    # hands pushing the wing (C): [{h_m, alpha_rad, at_s, for_s, ramp_s (0.3)}, ...]
    push: list = field(default_factory=list)

    def validate(self) -> None:
        """Refuse a scenario that cannot run, with a message naming the field."""
        if self.speed_mps is None and not self.profile:
            raise UserError(f"scenario {self.name}: give speed_mps or profile")
        speeds = [self.speed_mps] if self.speed_mps is not None else [u for _, u in self.profile]
        from .policy import load_policy

        cap = load_policy()["airspeed_max_m_s"]
        for u in speeds:
            if not (isinstance(u, (int, float)) and math.isfinite(u) and 0 <= u <= cap):
                raise UserError(f"scenario {self.name}: airspeed must be in [0, {cap:g}] m/s, got {u!r}")
        for key in ("speed_mps", "duration_s", "ic_h_m", "ic_alpha_rad", "tick_hz", "servo_hz"):
            v = getattr(self, key, None)
            if v is None and key in ("speed_mps", "servo_hz"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise UserError(f"scenario {self.name}: {key} must be a finite number, got {v!r}")
        for key in ("model", "gains"):
            v = getattr(self, key, None)
            if v is not None and not isinstance(v, str):
                raise UserError(f"scenario {self.name}: {key} must be a file name (a string), got {v!r}")
        if not (1.0 <= self.tick_hz <= 100_000.0):
            raise UserError(f"scenario {self.name}: tick_hz must be in [1, 100000], got {self.tick_hz}")
        if not (0 < self.duration_s <= 86400):
            raise UserError(f"scenario {self.name}: duration_s must be in (0, 86400], got {self.duration_s}")
        if self.duration_s * self.tick_hz < 10:
            raise UserError(
                f"scenario {self.name}: duration_s {self.duration_s} s is shorter than 10 ticks "
                f"({10 / self.tick_hz:g} s at {self.tick_hz:g} Hz)"
            )
        if self.cam not in ("linear", "nonlinear"):
            raise UserError(f"scenario {self.name}: cam must be linear or nonlinear, got {self.cam!r}")
        if self.friction not in ("none", "coulomb"):
            raise UserError(f"scenario {self.name}: friction must be none or coulomb, got {self.friction!r}")
        if self.numeric not in RUNNERS:
            raise UserError(f"scenario {self.name}: numeric must be float or fixed, got {self.numeric!r}")
        if self.servo_hz is not None and not (50 <= self.servo_hz <= 333):
            raise UserError(f"scenario {self.name}: servo_hz must be in [50, 333], got {self.servo_hz}")
        if abs(self.ic_h_m) > 0.04:
            raise UserError(f"scenario {self.name}: |ic_h_m| must be within the 0.04 m travel")
        if abs(self.ic_alpha_rad) > 0.4:
            raise UserError(f"scenario {self.name}: |ic_alpha_rad| must be below 0.4 rad")
        if not self.open_loop and not self.gains:
            raise UserError(f"scenario {self.name}: closed loop needs gains")
        if not (1 <= self.substeps <= 1000):
            raise UserError(f"scenario {self.name}: substeps must be in [1, 1000]")
        for e in self.excite:
            _check_excite(self.name, e)
        if self.excite and self.open_loop:
            raise UserError(
                f"scenario {self.name}: excitation needs an armed run (the firmware "
                "excites only while armed): give gains, e.g. a zero-feedback set"
            )
        if self.arm_at_s is not None:
            if self.open_loop:
                raise UserError(f"scenario {self.name}: arm_at_s and open_loop exclude each other")
            if not (isinstance(self.arm_at_s, (int, float)) and -1.3 <= self.arm_at_s <= self.duration_s):
                raise UserError(
                    f"scenario {self.name}: arm_at_s must be in [-1.3, duration_s] s, got {self.arm_at_s!r}"
                )
        for p in self.push:
            bad = set(p) - {"h_m", "alpha_rad", "at_s", "for_s", "ramp_s"}
            if bad or "at_s" not in p or "for_s" not in p:
                raise UserError(
                    f"scenario {self.name}: push wants h_m, alpha_rad, at_s, for_s (ramp_s), got {sorted(p)}"
                )
            vals = [float(p.get(k, 0.0)) for k in ("h_m", "alpha_rad", "at_s", "for_s", "ramp_s")]
            if (
                not all(math.isfinite(v) for v in vals)
                or abs(vals[0]) > 0.04
                or abs(vals[1]) > 0.4
                or vals[2] < -1.5
                or vals[3] < 0
                or not 0 <= float(p.get("ramp_s", 0.3)) <= 60
            ):
                raise UserError(f"scenario {self.name}: push out of range: {p}")
        unknown = set(self.faults) - {"glitch", "dropout", "gust", "impulse", "overrun", "gs_silent_at_s"}
        if unknown:
            raise UserError(f"scenario {self.name}: unknown fault kind(s) {sorted(unknown)}")


EXCITE_KINDS = ("step", "chirp", "prbs")


def _check_excite(name: str, e) -> None:
    """One ``excite`` item: kind, t_s, duration_s, amplitude_rad, and f0_hz/f1_hz (chirp) or
    bit_ticks/seed (prbs); the firmware checks the rest (amplitude limit, Nyquist)."""
    if not isinstance(e, dict) or e.get("kind") not in EXCITE_KINDS:
        raise UserError(f"scenario {name}: excite items need kind = step, chirp or prbs")
    need = {"step": (), "chirp": ("f0_hz", "f1_hz"), "prbs": ("bit_ticks", "seed")}[e["kind"]]
    for k in ("t_s", "duration_s", "amplitude_rad") + need:
        v = e.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise UserError(f"scenario {name}: excite {e['kind']}: {k} must be a number")
    if e["t_s"] < 0 or not 0 < e["duration_s"] <= 86400:
        raise UserError(f"scenario {name}: excite: need t_s >= 0 and 0 < duration_s <= 86400")
    if e["kind"] == "prbs" and not all(1 <= e[k] <= 65535 and e[k] == int(e[k]) for k in need):
        raise UserError(f"scenario {name}: excite prbs: bit_ticks and seed must be integers 1..65535")


_FIELDS = {f.name for f in dataclasses.fields(Scenario)}


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file; paths inside it are relative to the file or the repository.

    Parameters
    ----------
    path : str or Path
        The scenario file; its keys are :class:`Scenario`'s fields (``name`` defaults to the
        file's stem).

    Returns
    -------
    Scenario
        The scenario, validated; a :class:`UserError` naming the file for an unknown key or a
        bad value.
    """
    p = Path(path)
    from .fileio import load_toml_file

    raw = load_toml_file(p, "scenario file")
    unknown = set(raw) - _FIELDS
    if unknown:
        raise UserError(f"scenario file {p}: unknown key(s) {sorted(unknown)}")
    raw.setdefault("name", p.stem)
    for key in ("model", "gains"):
        if isinstance(raw.get(key), str):
            cand = [p.parent / raw[key], REPO_ROOT / raw[key]]
            raw[key] = str(next((c for c in cand if c.exists()), cand[-1]))
    if "noise_counts" in raw:
        raw["noise_counts"] = tuple(raw["noise_counts"])
    try:
        sc = Scenario(**raw)
    except TypeError as exc:
        raise UserError(f"scenario file {p}: {exc}") from None
    sc.validate()
    return sc


def runner_args(
    sc: Scenario, gains_bin: Path | None, out: Path, rig_txt: Path, model_file: Path | None = None
) -> list[str]:
    """The runner's command line for a scenario.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    gains_bin : Path or None
        The runner's copy of the gain set (:func:`write_runner_gains`); None open loop.
    out : Path
        The run folder.
    rig_txt : Path
        The firmware's rig parameters (``rig_config.txt`` of :mod:`aeroctl.rigcodegen`).
    model_file : Path, optional
        The model as the runner reads it (:func:`write_runner_model`); ``sc.model`` by default.

    Returns
    -------
    list of str
        The executable, ``--out`` and :func:`scenario_options`.
    """
    return [str(RUNNERS[sc.numeric]), "--out", str(out)] + scenario_options(sc, gains_bin, rig_txt, model_file)


def plant_options(sc: Scenario) -> list[str]:
    """The plant's options of a scenario, common to the host runner and the QEMU plant server.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    list of str
        ``--tick-hz``, ``--substeps``, ``--cam``, ``--friction``, ``--ic`` and, where the
        scenario sets them, ``--servo-hz`` and ``--no-stops``; numbers written by ``repr``.
    """
    a = ["--tick-hz", repr(sc.tick_hz), "--substeps", str(sc.substeps), "--cam", sc.cam, "--friction", sc.friction]
    a += ["--ic", f"{sc.ic_h_m!r},{sc.ic_alpha_rad!r}"]
    if sc.servo_hz is not None:
        a += ["--servo-hz", repr(float(sc.servo_hz))]
    if not sc.hard_stops:
        a.append("--no-stops")
    return a


def scenario_options(sc: Scenario, gains_bin: Path | None, rig_txt: Path, model_file: Path | None = None) -> list[str]:
    """The runner options of a scenario, without the executable and --out (a --batch line).

    Parameters
    ----------
    sc : Scenario
        The scenario.
    gains_bin : Path or None
        The runner's copy of the gain set; None open loop.
    rig_txt : Path
        The firmware's rig parameters file.
    model_file : Path, optional
        The model as the runner reads it (:func:`write_runner_model`); ``sc.model`` by default.

    Returns
    -------
    list of str
        The options, numbers written by ``repr`` (exact).
    """
    a = [
        "--model",
        str(model_file or sc.model),
        "--rig",
        str(rig_txt),
        "--duration",
        repr(sc.duration_s),
        "--seed",
        str(sc.seed),
    ]
    a += plant_options(sc)
    if sc.speed_mps is not None:
        a += ["--speed", repr(float(sc.speed_mps))]
    else:
        a += ["--profile", ",".join(f"{t!r}:{u!r}" for t, u in sc.profile)]
        if sc.profile_steps:
            a.append("--profile-steps")
    if any(sc.noise_counts):
        a += ["--noise", f"{sc.noise_counts[0]!r},{sc.noise_counts[1]!r}"]
    if sc.open_loop:
        a.append("--open-loop")
    elif gains_bin is not None:
        a += ["--gains", str(gains_bin)]
    f = sc.faults
    for g in f.get("glitch", []):
        a += ["--glitch", f"{g['channel']}:{g['t_s']!r}:{int(g['jump_counts'])}:{int(g.get('ticks', 0))}"]
    for d in f.get("dropout", []):
        a += ["--dropout", f"{d['channel']}:{d['t_s']!r}:{int(d['ticks'])}"]
    for g in f.get("gust", []):
        a += ["--gust", f"{g['t_s']!r}:{g['duration_s']!r}:{g['peak_mps']!r}"]
    for i in f.get("impulse", []):
        a += ["--impulse", f"{i['t_s']!r}:{i['duration_s']!r}:{i.get('force_n', 0.0)!r}:{i.get('moment_nm', 0.0)!r}"]
    for o in f.get("overrun", []):
        a += ["--overrun", f"{o['t_s']!r}:{int(o['missed'])}"]
    for e in sc.excite:
        extra = {
            "step": [],
            "chirp": [e.get("f0_hz"), e.get("f1_hz")],
            "prbs": [int(e.get("bit_ticks", 0)), int(e.get("seed", 0))],
        }[e["kind"]]
        a += [
            "--excite",
            ":".join(
                [e["kind"]]
                + [repr(float(e[k])) for k in ("t_s", "duration_s", "amplitude_rad")]
                + [repr(x) for x in extra]
            ),
        ]
    if sc.arm_at_s is not None:
        a += ["--arm-at", repr(float(sc.arm_at_s))]
    for p in sc.push:
        a += [
            "--push",
            f"h={float(p.get('h_m', 0.0))!r},alpha={float(p.get('alpha_rad', 0.0))!r},"
            f"at={float(p['at_s'])!r},for={float(p['for_s'])!r},ramp={float(p.get('ramp_s', 0.3))!r}",
        ]
    if "gs_silent_at_s" in f:
        a += ["--gs-silent-at", repr(float(f["gs_silent_at_s"]))]
    return a


def ensure_runner(numeric: str = "float") -> Path:
    """Build the runner with make if it is missing (a fresh clone), else return its path.

    Parameters
    ----------
    numeric : str
        ``"float"`` or ``"fixed"``.

    Returns
    -------
    Path
        The runner executable; a :class:`UserError` when it cannot be built.
    """
    exe = RUNNERS[numeric]
    if not exe.exists():
        r = subprocess.run(["make", "-s", "-C", str(REPO_ROOT), "sim-runner"], capture_output=True, text=True)
        if r.returncode != 0 or not exe.exists():
            tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["(no output)"]
            raise UserError(f"could not build the sim runner: {tail[0]}")
    return exe


def runner_columns(n_xhat: int, numeric: str = "float") -> list[tuple[str, str]]:
    """The run file's columns as the host runner writes them (``aeroctl-sim --columns N``).

    The runner's column table is the one definition of a run file's columns; a writer of run
    files of another target (:func:`aeroctl.target.run_qemu_scenario`) takes them from here.

    Parameters
    ----------
    n_xhat : int
        Observer states recorded (``xhat_0`` .. ``xhat_{n_xhat-1}``), 1 to 16.
    numeric : str
        Which runner to ask, ``"float"`` or ``"fixed"`` (both write the same columns).

    Returns
    -------
    list of (str, str)
        Column name and numpy type code (``"f8"``, ``"u4"``, ...) in record order.
    """
    import json

    exe = ensure_runner(numeric)
    r = subprocess.run([str(exe), "--columns", str(int(n_xhat))], capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise UserError(f"{exe} --columns {n_xhat}: {tail[0]} (an old build? make sim-runner)")
    return [(str(n), str(t)) for n, t in json.loads(r.stdout)]


def run_scenario(sc: Scenario, out_dir: str | Path) -> tuple[Run, dict]:
    """Run one scenario into ``out_dir`` (run.bin, gains.toml; the runner's gains.bin, model.bin); return the run and its verdict.

    Parameters
    ----------
    sc : Scenario
        The scenario (validated here).
    out_dir : str or Path
        The run folder (created).

    Returns
    -------
    run : Run
        The recorded run (:func:`aeroctl.runfile.read_run`).
    result : dict
        :func:`aeroctl.analysis.classify` of it, plus the scenario's name, the runner's exit
        code and messages, the gain set flown and the run file's path.
    """
    sc.validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ensure_runner(sc.numeric)
    gains_bin = None
    gs = None
    if not sc.open_loop:
        gs = load_gainset(sc.gains)
        if abs(gs.tick_hz - sc.tick_hz) > 1e-9:
            raise UserError(f"gain set {sc.gains} was designed for {gs.tick_hz} Hz, scenario ticks at {sc.tick_hz} Hz")
        gains_bin = write_runner_gains(gs, out / "gains.bin")
        (out / "gains.toml").write_bytes(gainset_bytes(gs))  # the run's record of the set it flew
    # The firmware's rig parameters come from the same model file as the plant's physics.
    from .model import load_model
    from .rigcodegen import write_rig_files

    load_model(sc.model)  # one-line error for a bad model file before anything runs
    _, rig_txt = write_rig_files(sc.model, out)
    args = runner_args(sc, gains_bin, out, rig_txt, write_runner_model(sc.model, out / "model.bin"))
    r = subprocess.run(args, capture_output=True, text=True)
    if r.returncode == 2:
        raise UserError((r.stderr.strip().splitlines() or ["runner failed"])[-1])
    if r.returncode != 0 and not (out / "run.bin").exists():
        raise UserError(f"sim runner exited {r.returncode}: {r.stderr.strip()[-300:]}")
    run = read_run(out / "run.bin")
    res = classify(run, trip_names=run.meta.get("trip_reasons"))
    res["scenario"] = sc.name
    res["runner_exit"] = r.returncode
    res["runner_messages"] = [ln for ln in r.stderr.splitlines() if ln.strip()]
    res["gains"] = None if sc.open_loop else {"file": sc.gains, "name": gs.name, "hash": gs.file_sha256}
    res["run_file"] = str(out / "run.bin")
    return run, res


def run_batch(scenarios: list[Scenario], work_dir: str | Path | None = None, on_result=None) -> list[dict]:
    """Run many scenarios in one runner process per numeric build, without run files.

    Each scenario becomes one line of the runner's ``--batch`` file; the runner keeps the
    ticks in memory and prints, per scenario, the verdict and figures that
    :func:`aeroctl.analysis.classify` gives for a recorded run (same keys; ``dominant_freq_hz``
    is the mean-crossing rate of alpha), plus ``rms_h_m_last_half``,
    ``rms_alpha_deg_last_half`` and ``ticks``. No per-tick file is written, and the process
    start, model and gain parsing are paid once per line instead of once per run.

    Parameters
    ----------
    scenarios : list of Scenario
        Validated here; any mix of models, gain sets, float and fixed builds.
    work_dir : path, optional
        Where the gain and rig files and the batch file go (a temporary folder by default).
    on_result : callable, optional
        ``on_result(index, result)`` as each scenario finishes (progress bars).

    Returns
    -------
    list of dict
        One per scenario, in order, with ``scenario`` (its name) and ``runner_exit``.

    Examples
    --------
    >>> res = run_batch([Scenario(speed_mps=u, ic_h_m=0.01, gains=PAPER_GAINS) for u in (12, 16)])
    >>> [r["verdict"] for r in res]                                  # doctest: +SKIP
    ['decayed', 'tripped']
    """
    import json
    import tempfile

    from .model import load_model
    from .rigcodegen import write_rig_files

    scenarios = list(scenarios)
    if not scenarios:
        return []
    for sc in scenarios:
        sc.validate()
    tmp_ctx = tempfile.TemporaryDirectory(prefix="aeroctl-batch-") if work_dir is None else None
    wd = Path(tmp_ctx.name if tmp_ctx else work_dir)
    wd.mkdir(parents=True, exist_ok=True)
    try:
        rigs: dict[str, Path] = {}
        models: dict[str, Path] = {}
        gains: dict[str, Path] = {}
        lines: dict[str, list[tuple[int, str]]] = {}
        for i, sc in enumerate(scenarios):
            if sc.model not in rigs:
                load_model(sc.model)  # one-line error for a bad model file before anything runs
                d = wd / f"rig{len(rigs)}"
                d.mkdir(exist_ok=True)
                rigs[sc.model] = write_rig_files(sc.model, d)[1]
                models[sc.model] = write_runner_model(sc.model, d / "model.bin")
            gbin = None
            if not sc.open_loop:
                if sc.gains not in gains:
                    gs = load_gainset(sc.gains)
                    if abs(gs.tick_hz - sc.tick_hz) > 1e-9:
                        raise UserError(
                            f"gain set {sc.gains} was designed for {gs.tick_hz} Hz, "
                            f"scenario {sc.name} ticks at {sc.tick_hz} Hz"
                        )
                    gains[sc.gains] = write_runner_gains(gs, wd / f"gains{len(gains)}.bin")
                gbin = gains[sc.gains]
            opts = scenario_options(sc, gbin, rigs[sc.model], models[sc.model])
            bad = [o for o in opts if not o or any(c.isspace() for c in o)]
            if bad:
                raise UserError(f"scenario {sc.name}: {bad[0]!r}: batch lines take no whitespace in paths or values")
            lines.setdefault(sc.numeric, []).append((i, " ".join(opts)))
        results: list[dict | None] = [None] * len(scenarios)
        for numeric, rows in lines.items():
            exe = ensure_runner(numeric)
            bfile = wd / f"batch-{numeric}.txt"
            bfile.write_text("".join(line + "\n" for _, line in rows))
            proc = subprocess.Popen(
                [str(exe), "--batch", str(bfile)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
            k = 0
            for out_line in proc.stdout:
                if not out_line.strip():
                    continue
                rec = json.loads(out_line)
                i = rows[k][0]
                rec["scenario"] = scenarios[i].name
                rec["runner_exit"] = rec.pop("exit_code")
                rec.pop("name", None)
                rec.pop("line", None)
                results[i] = rec
                k += 1
                if on_result is not None:
                    on_result(i, rec)
            err = proc.stderr.read()
            rc = proc.wait()
            if rc == 2 or k != len(rows):
                msg = (err.strip().splitlines() or [f"sim runner exited {rc}"])[-1]
                raise UserError(msg)
        return results  # type: ignore[return-value]
    finally:
        if tmp_ctx is not None:
            tmp_ctx.cleanup()
