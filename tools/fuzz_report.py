"""`make fuzz`: run the rig libFuzzer targets, then measure what they reached.

For each numeric build (float, fixed) it runs ``fuzz_rig_<build>`` for ``--seconds`` on one core
(``nice -n 19``, ``-jobs`` not used) with a corpus folder under ``--build`` seeded from
``--seeds``, keeps libFuzzer's final stats (executions, edge coverage ``cov:``, features) and
any crash file, then replays the whole corpus through the coverage build ``cov_rig_<build>``
and reads line coverage per source file from ``llvm-cov report``. Prints a table and writes
``report.json``; exits 1 when a build crashed or a required file (link.c, gains.c, app.c,
safety.c) is below ``--min-lines`` percent of lines in either build.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

REQUIRED = ("link.c", "gains.c", "app.c", "safety.c")


def _tool(name: str) -> str:
    for cand in (name, f"{name}-14", f"{name}-15", f"{name}-16"):
        if shutil.which(cand):
            return cand
    raise SystemExit(f"fuzz: {name} not found (install llvm)")


def run_fuzzer(binary: Path, corpus: Path, seeds: Path, seconds: int, work: Path) -> dict:
    corpus.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    for old in work.glob("crash-*"):
        old.unlink()
    cmd = [
        "nice",
        "-n",
        "19",
        str(binary.resolve()),
        f"-max_total_time={seconds}",
        "-max_len=4096",
        "-print_final_stats=1",
        "-timeout=20",
        "-rss_limit_mb=2048",
        str(corpus.resolve()),
        str(seeds.resolve()),
    ]
    log = work / "fuzz.log"
    with open(log, "w") as fh:
        rc = subprocess.run(cmd, cwd=work, stdout=fh, stderr=subprocess.STDOUT).returncode
    text = log.read_text(errors="replace")
    stats = dict(re.findall(r"^stat::(\w+):\s+(\d+)", text, re.M))
    cov = re.findall(r"\bcov: (\d+) ft: (\d+)", text)
    crashes = (
        sorted(str(p) for p in work.glob("crash-*"))
        + sorted(str(p) for p in work.glob("leak-*"))
        + sorted(str(p) for p in work.glob("timeout-*"))
    )
    return {
        "seconds": seconds,
        "exit_code": rc,
        "executions": int(stats.get("number_of_executed_units", 0)),
        "exec_per_s": int(stats.get("average_exec_per_sec", 0)),
        "edges": int(cov[-1][0]) if cov else 0,
        "features": int(cov[-1][1]) if cov else 0,
        "corpus_files": sum(1 for _ in corpus.iterdir()),
        "crashes": crashes,
        "log": str(log),
    }


def line_coverage(cov_bin: Path, corpus: Path, seeds: Path, work: Path) -> dict:
    for old in work.glob("cov-*.profraw"):
        old.unlink()
    env = dict(os.environ, LLVM_PROFILE_FILE=str(work.resolve() / "cov-%p.profraw"))
    r = subprocess.run(
        ["nice", "-n", "19", str(cov_bin.resolve()), "-runs=0", str(corpus.resolve()), str(seeds.resolve())],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    raws = sorted(str(p) for p in work.glob("cov-*.profraw"))
    if r.returncode != 0 or not raws:
        raise SystemExit(
            f"fuzz: the coverage replay of {corpus} failed (exit {r.returncode}): "
            f"{(r.stderr.strip().splitlines() or ['no output'])[-1]}"
        )
    data = work / "cov.profdata"
    subprocess.run([_tool("llvm-profdata"), "merge", "-sparse", *raws, "-o", str(data)], check=True)
    out = subprocess.run(
        [_tool("llvm-cov"), "report", str(cov_bin), f"-instr-profile={data}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    files = {}
    for line in out.splitlines():
        parts = line.split()
        # Filename Regions Missed Cover Functions Missed Executed Lines Missed Cover ...
        if len(parts) >= 10 and parts[0].endswith(".c") and parts[3].endswith("%"):
            name = parts[0]
            files[name] = {
                "lines": int(parts[7]),
                "lines_missed": int(parts[8]),
                "line_cover_pct": float(parts[9].rstrip("%")),
                "region_cover_pct": float(parts[3].rstrip("%")),
            }
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, required=True, help="folder of fuzz_rig_*/cov_rig_* (build/fuzz)")
    ap.add_argument("--seconds", type=int, default=60, help="libFuzzer time per numeric build")
    ap.add_argument("--min-lines", type=float, default=90.0, help="required line coverage, percent")
    ap.add_argument("--seeds", type=Path, required=True, help="seed corpus folder")
    ap.add_argument("--builds", default="float,fixed", help="comma-separated numeric builds")
    a = ap.parse_args(argv)
    report = {"builds": {}, "required_files": list(REQUIRED), "min_line_cover_pct": a.min_lines}
    ok = True
    for b in a.builds.split(","):
        work = a.build / f"run-{b}"
        print(f"== fuzz_rig_{b}: {a.seconds} s", flush=True)
        r = run_fuzzer(a.build / f"fuzz_rig_{b}", a.build / f"corpus-{b}", a.seeds, a.seconds, work)
        r["files"] = line_coverage(a.build / f"cov_rig_{b}", a.build / f"corpus-{b}", a.seeds, work)
        report["builds"][b] = r
        print(
            f"   executions {r['executions']:,} ({r['exec_per_s']}/s), edges {r['edges']}, "
            f"corpus {r['corpus_files']}, crashes {len(r['crashes'])}"
        )
        for name in sorted(r["files"]):
            f = r["files"][name]
            if not name.startswith(("firmware/core/", "../")) and "/core/" not in name:
                continue
            mark = ""
            if Path(name).name in REQUIRED and f["line_cover_pct"] < a.min_lines:
                mark = f"  below {a.min_lines:g} %"
                ok = False
            print(
                f"   {Path(name).name:16s} lines {f['line_cover_pct']:6.2f} % ({f['lines'] - f['lines_missed']}/{f['lines']}){mark}"
            )
        missing = [n for n in REQUIRED if not any(Path(k).name == n for k in r["files"])]
        if missing:
            print(f"   no coverage data for {', '.join(missing)}")
            ok = False
        if r["crashes"] or r["exit_code"] != 0:
            print(f"   CRASH: exit {r['exit_code']}, {r['crashes']} (log {r['log']})")
            ok = False
    out = a.build / "report.json"
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"report: {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
