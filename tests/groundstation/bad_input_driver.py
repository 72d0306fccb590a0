"""Runs every case of the bad-input corpus (tests/badinput/test_bad_input.py): ``aeroctl`` verbs
and the module CLIs on damaged, hostile or absurd input. The modules are imported once; each
case runs in a forked child (2 GiB address-space limit, an alarm) so a case that eats memory or
hangs is a result, not the end of the run. For each case it records the exit code, stderr,
whether an exception escaped (a traceback), a hang or a death by signal. Prints one JSON list."""

from __future__ import annotations

import contextlib
import io
import json
import runpy
import signal
import sys
import traceback


class Hang(BaseException):
    pass


def _alarm(*_):
    raise Hang()


def run_case(argv: list[str], timeout_s: int) -> dict:
    err, out = io.StringIO(), io.StringIO()
    res = {"argv": argv, "rc": None, "stderr": "", "traceback": None, "hang": False}
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout_s)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            if argv[0] == "aeroctl":
                from aeroctl.cli import main

                res["rc"] = main(argv[1:])
            else:  # python -m MODULE ARGS
                sys.argv = [argv[0], *argv[1:]]
                try:
                    runpy.run_module(argv[0], run_name="__main__")
                    res["rc"] = 0
                except SystemExit as exc:
                    res["rc"] = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except SystemExit as exc:
        res["rc"] = exc.code if isinstance(exc.code, int) else 1
    except Hang:
        res["hang"] = True
    except BaseException:  # noqa: BLE001  (what we are looking for)
        res["traceback"] = traceback.format_exc()[-1500:]
    finally:
        signal.alarm(0)
    res["stderr"] = err.getvalue()
    return res


def run_forked(argv: list[str], timeout_s: int) -> dict:
    import os
    import resource
    import time

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        os.close(r)
        try:
            resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
            res = run_case(argv, timeout_s)
            data = json.dumps(res).encode()
        except BaseException:  # noqa: BLE001
            data = json.dumps(
                {"argv": argv, "rc": None, "stderr": "", "hang": False, "traceback": traceback.format_exc()[-1500:]}
            ).encode()
        with os.fdopen(w, "wb") as f:
            f.write(data)
        os._exit(0)
    os.close(w)
    chunks = []
    with os.fdopen(r, "rb") as f:
        chunks.append(f.read())
    end = time.monotonic() + timeout_s + 30
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > end:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            return {"argv": argv, "rc": None, "stderr": "", "traceback": None, "hang": True}
        time.sleep(0.01)
    data = b"".join(chunks)
    if not data:
        return {
            "argv": argv,
            "rc": None,
            "stderr": "",
            "hang": False,
            "traceback": f"child died (wait status {status}): out of memory or a signal",
        }
    return json.loads(data)


def main() -> None:
    import importlib
    import os

    # warm: the children fork from here, so the heavy imports are paid once
    for mod in (
        "numpy",
        "scipy.linalg",
        "scipy.optimize",
        "matplotlib",
        "matplotlib.pyplot",
        "control",
        "lcm",
        "rerun",
        "aeroctl.cli",
        "aeroctl.closedloop",
        "aeroctl.design",
        "aeroctl.simrun",
        "aeroctl.identify",
        "aeroctl.plots",
        "aeroctl.ops.logger",
        "aeroctl.ops.bridge",
    ):
        try:
            importlib.import_module(mod)
        except Exception:  # noqa: BLE001  (a missing optional module is imported by the case)
            pass
    progress = os.environ.get("BAD_INPUT_PROGRESS")

    cases = json.loads(sys.stdin.read())
    results = []
    for k, c in enumerate(cases):
        if progress:
            with open(progress, "a") as f:
                f.write(f"{k} {' '.join(c['argv'])}\n")
        results.append(run_forked(c["argv"], c.get("timeout_s", 60)))
    print(json.dumps(results))


if __name__ == "__main__":
    main()
