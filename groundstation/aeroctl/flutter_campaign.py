"""A flutter-test campaign: step the airspeed up, excite, identify, predict, stop before the edge.

At each airspeed of the list the wing is excited through the flap (the firmware excites only
while armed: the open-loop campaign arms the zero-feedback set ``gains/sets/openloop-1-13.toml``,
the closed-loop one the controller's set), the run is logged and identified
(:mod:`aeroctl.ident_aero`), and the prediction over all runs so far (:mod:`aeroctl.margin`) is
printed. Before the next airspeed the campaign checks the predicted speed margin
``1 - U_next / U_low`` (U_low: the lower end of the prediction's band) and stops when it falls
below the threshold, or when a run trips or its identification finds a mode with negative damping.

Two ways to fly a step: :class:`SimStepper` runs the firmware host build against the simulator
(``aeroctl sim``'s runner, with encoder noise), :class:`RigStepper` talks to the rig through the
bridge (``aeroctl airspeed``, ``arm``, ``excite``, ``disarm``, with ``aeroctl log`` recording).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .errors import UserError
from .paths import GAIN_SETS_DIR

OPEN_LOOP_GAINS = GAIN_SETS_DIR / "openloop-1-13.toml"
CAMPAIGN_FILE = "campaign.json"


@dataclass
class Excitation:
    """What each step excites: PRBS (``bit_hz``) or a linear chirp f0 -> f1, amplitude [deg]."""

    kind: str = "prbs"
    amplitude_deg: float = 3.0
    duration_s: float = 30.0
    bit_hz: float = 20.0
    f0_hz: float = 0.5
    f1_hz: float = 8.0
    seed: int = 1

    def validate(self, tick_hz: float = 1000.0) -> None:
        from .verbs.excite import check_excitation

        if self.kind not in ("prbs", "chirp"):
            raise UserError(f"--excite must be prbs or chirp, got {self.kind!r}")
        check_excitation(self.kind, self.amplitude_deg, self.f0_hz, self.f1_hz, self.bit_hz, self.duration_s, tick_hz)
        if self.amplitude_deg <= 0:
            raise UserError("--amplitude-deg must be > 0")
        if self.kind == "prbs" and round(tick_hz / self.bit_hz) > 65535:
            raise UserError("--bit-hz too low for the tick rate")

    def scenario_item(self, tick_hz: float = 1000.0) -> dict:
        d = {
            "kind": self.kind,
            "t_s": 0.1,
            "duration_s": self.duration_s,
            "amplitude_rad": math.radians(self.amplitude_deg),
        }
        if self.kind == "prbs":
            d.update(bit_ticks=max(1, int(round(tick_hz / self.bit_hz))), seed=self.seed)
        else:
            d.update(f0_hz=self.f0_hz, f1_hz=self.f1_hz)
        return d


def parse_speed_list(text: str) -> list[float]:
    """The airspeeds of ``campaign --speeds``, as :func:`aeroctl.design.parse_speeds` reads them.

    Parameters
    ----------
    text : str
        ``start:stop:step`` (stop included when on the grid) or a comma list, increasing, m/s.

    Returns
    -------
    list of float
        The airspeeds [m/s], each at least 0.5 (identification needs some flow); errors name
        ``--speeds``.
    """
    from .design import parse_speeds

    try:
        speeds = parse_speeds(text)
    except UserError as exc:
        raise UserError(str(exc).replace("--schedule", "--speeds")) from None
    if speeds[0] < 0.5:
        raise UserError("--speeds: identification at airspeed needs at least 0.5 m/s")
    return speeds


# --------------------------------------------------------------------------------- steppers
class SimStepper:
    """One step = one run of the firmware host build against the simulated rig."""

    target = "sim"

    def __init__(self, gains: str, model: str, noise_counts=(1.0, 1.0), seed: int = 1, numeric: str = "float"):
        self.gains, self.model, self.noise, self.seed, self.numeric = gains, model, noise_counts, seed, numeric

    def fly(self, U: float, exc: Excitation, out: Path) -> dict:
        from .simrun import Scenario, run_scenario

        sc = Scenario(
            name=f"campaign-{U:g}",
            model=self.model,
            gains=self.gains,
            speed_mps=U,
            duration_s=exc.duration_s + 0.2,
            noise_counts=tuple(self.noise),
            seed=self.seed,
            numeric=self.numeric,
            excite=[exc.scenario_item()],
        )
        _, res = run_scenario(sc, out)
        tripped = res.get("tripped")
        return {
            "run": str(out / "run.bin"),
            "tripped": tripped["reason"] if tripped else None,
            "verdict": res["verdict"],
        }


class RigStepper:
    """One step on the rig through the bridge: the operator sets the tunnel, then the campaign
    sends the airspeed, arms the set, starts ``aeroctl log``, excites, waits, disarms."""

    target = "rig"

    def __init__(self, gains: str, link_args, ask=input, settle_s: float = 2.0):
        from .gainset import load_gainset

        self.gains = gains
        self.gs = load_gainset(gains)
        self.link = link_args
        self.ask = ask
        self.settle_s = settle_s

    def _client(self):
        from .ops.common import open_client

        return open_client(self.link)

    def fly(self, U: float, exc: Excitation, out: Path) -> dict:
        from .ops.client import STATE_NAMES, NoAnswer
        from .ops.common import command_t
        from .verbs.arm import arm_checked

        if self.gs.entry_for(U) is None:
            raise UserError(f"gain set {self.gains} does not cover {U:g} m/s: the firmware would refuse to arm")
        self.ask(f"campaign: set the tunnel to {U:g} m/s, wait for it to settle, press Enter ")
        cmd = command_t()
        out.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ)
        log_cmd = [sys.executable, "-m", "aeroctl.ops.cli", "log", "--out", str(out), "--force"]
        if getattr(self.link, "lcm_url", None):
            log_cmd += ["--lcm-url", self.link.lcm_url]
        client = self._client()
        logger = None
        tripped = None
        try:
            status, _ = client.wait_status(client.timeout_s * (client.retries + 1), want_telemetry=False)
            exc.validate(float(status.tick_rate_hz))
            client.check(client.command(cmd.OP_SELECT_AIRSPEED, f"airspeed {U:g} m/s", airspeed_m_s=U), "airspeed")
            logger = _start_logger(log_cmd, env, out)
            arm_checked(client, self.gs.set_hash())
            time.sleep(self.settle_s)
            kind = getattr(cmd, f"EXCITE_{exc.kind.upper()}")
            f0 = exc.bit_hz if exc.kind == "prbs" else exc.f0_hz
            client.check(
                client.command(
                    cmd.OP_EXCITE_START,
                    f"excitation {exc.kind}",
                    excite_kind=kind,
                    excite_amplitude_rad=math.radians(exc.amplitude_deg),
                    excite_f0_hz=f0,
                    excite_f1_hz=exc.f1_hz,
                    excite_duration_s=exc.duration_s,
                ),
                "excitation",
            )
            # wait by the firmware's clock (a host build on a loaded PC runs behind the wall)
            status, _ = client.wait_status(client.timeout_s * (client.retries + 1), want_telemetry=False)
            t_end = status.uptime_us / 1e6 + exc.duration_s + 0.2
            wall_end = time.monotonic() + 10 * exc.duration_s + 30
            while time.monotonic() < wall_end:
                try:  # the periodic status (2 Hz): nothing sent while the wing is excited
                    status, _ = client.wait_status(1.5, request=False, want_telemetry=False)
                except NoAnswer:
                    continue
                if STATE_NAMES.get(status.safety_state) != "armed":
                    tripped = STATE_NAMES.get(status.safety_state, str(status.safety_state))
                    break
                if status.uptime_us / 1e6 >= t_end:
                    break
        finally:
            try:
                client.check(client.command(cmd.OP_DISARM, "disarm"), "disarm")
            except UserError as e:
                sys.stderr.write(f"campaign: disarm failed ({e}): disarm by hand\n")
            client.close()
            if logger is not None:
                time.sleep(0.3)
                logger.send_signal(signal.SIGINT)
                try:
                    logger.wait(60)
                except subprocess.TimeoutExpired:
                    logger.kill()
                    logger.wait()
        from .ident_aero import RUN_INFO

        (out / RUN_INFO).write_text(
            json.dumps(
                {"airspeed_mps": U, "gains": str(Path(self.gains).resolve()), "excitation": exc.__dict__}, indent=2
            )
            + "\n"
        )
        return {"run": str(out), "tripped": tripped, "verdict": "tripped" if tripped else "ran"}


def _start_logger(argv, env, out: Path, timeout_s: float = 60.0):
    """``aeroctl log`` into the step's folder, once it is recording (its first progress line:
    before that a SIGINT would end it without its summary, and the arm would go unrecorded)."""
    err = open(out / "log.txt", "w")
    p = subprocess.Popen(argv, env=env, stdout=err, stderr=subprocess.STDOUT)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if "log: " in (out / "log.txt").read_text():
            return p
        if p.poll() is not None:
            break
        time.sleep(0.1)
    p.kill()
    p.wait()
    raise UserError(f"aeroctl log did not start recording into {out}: {(out / 'log.txt').read_text().strip()[-300:]}")


# --------------------------------------------------------------------------------- campaign
@dataclass
class CampaignResult:
    closed_loop: bool
    steps: list = field(default_factory=list)
    stopped: str = ""
    prediction: dict | None = None
    png: str = ""

    def to_json(self) -> dict:
        return {
            "closed_loop": self.closed_loop,
            "steps": self.steps,
            "stopped": self.stopped,
            "prediction": self.prediction,
            "png": self.png,
        }


def run_campaign(
    stepper,
    speeds: list[float],
    exc: Excitation,
    out: Path,
    rho: float,
    min_margin: float | None = 0.1,
    order=None,
    segments: int = 4,
    say=print,
    gains_file: str | None = None,
) -> CampaignResult:
    """Fly the speeds in order; after each step identify, predict and print.

    It stops early when the next speed's predicted margin is below ``min_margin``, a run trips,
    or a mode is identified with negative damping. Writes ``out/campaign.json`` after every
    step and redraws ``out/campaign.png`` after every identified one.

    Parameters
    ----------
    stepper : SimStepper or RigStepper
        Flies one step: ``fly(U, exc, run_dir)`` returns the run file and whether it tripped.
    speeds : list of float
        Airspeeds [m/s], increasing (:func:`parse_speed_list`).
    exc : Excitation
        The flap excitation of every step.
    out : Path
        Campaign folder: one ``U<speed>`` run folder per step.
    rho : float
        Air density [kg/m^3], for the dynamic pressure the predictors extrapolate in.
    min_margin : float or None
        Stop before a speed whose predicted margin 1 - U / U_low is below this, in [0, 1)
        (None: never stop on the prediction).
    order : int or None
        Identification model order (None: the default for open or closed loop).
    segments : int
        Batch-means segments for the confidence intervals.
    say : callable(str)
        Where the progress lines go (``print``, or a list's ``append`` for ``--json``).
    gains_file : str or None
        The gain set flown, recorded in the campaign file.

    Returns
    -------
    CampaignResult
        The steps flown, why the campaign stopped, the last prediction and the plot's path.
    """
    from .ident_aero import identify_aero, load_io_record
    from .margin import plot_margin, predict
    from .verbs.margin import report_lines

    if min_margin is not None and not 0 <= min_margin < 1:
        raise UserError(f"--min-margin must be in [0, 1), got {min_margin}")
    out.mkdir(parents=True, exist_ok=True)
    idents, res, title = [], None, ""
    result = CampaignResult(closed_loop=False)
    png = out / "campaign.png"

    def save():
        (out / CAMPAIGN_FILE).write_text(json.dumps(result.to_json(), indent=2) + "\n")

    for U in speeds:
        if res is not None and min_margin is not None:
            m = res.margin_at(U)
            if m is not None and m < min_margin:
                result.stopped = f"before {U:g} m/s: predicted margin {100 * m:.1f} % is below {100 * min_margin:g} %"
                say(f"stop             {result.stopped}")
                plot_margin(idents, res, rho, png, title=title + f"; stopped before {U:g} m/s", refused_mps=U)
                break
        run_dir = out / f"U{U:06.2f}"
        say(
            f"step             {U:g} m/s: exciting ({exc.kind}, {exc.amplitude_deg:g} deg, "
            f"{exc.duration_s:g} s) on the {stepper.target}"
        )
        flown = stepper.fly(U, exc, run_dir)
        step = {"airspeed_mps": U, **flown}
        result.steps.append(step)
        if flown["tripped"]:
            result.stopped = f"at {U:g} m/s: the run tripped ({flown['tripped']})"
            say(f"stop             {result.stopped}")
            save()
            break
        try:
            ident = identify_aero(load_io_record(flown["run"], gains=gains_file), rho, order=order, segments=segments)
        except UserError as exc_:
            step["identification_error"] = str(exc_)
            say(f"identification   {U:g} m/s: {exc_}")
            save()
            continue
        idents.append(ident)
        result.closed_loop = ident.closed_loop
        step["modes"] = [{"freq_hz": m.freq_hz, "zeta": m.zeta, "zeta_ci": m.zeta_ci} for m in ident.modes]
        say("modes            " + ", ".join(f"{m.freq_hz:.3f} Hz ζ {m.zeta:.4f}" for m in ident.modes))
        res = predict(idents, rho)
        result.prediction = res.to_json()
        for ln in report_lines(res):
            say(f"                 {ln}")
        title = (
            f"{'closed-loop' if res.closed_loop else 'open-loop'} campaign on the "
            f"{stepper.target}, {len(idents)} run(s) at {speeds[0]:g}..{U:g} m/s"
        )
        plot_margin(idents, res, rho, png, title=title)
        result.png = str(png)
        save()
        if any(m.zeta < 0 for m in ident.modes):
            result.stopped = f"at {U:g} m/s: a mode is identified with negative damping"
            say(f"stop             {result.stopped}")
            break
    else:
        result.stopped = result.stopped or "all speeds flown"
    save()
    return result
