#!/usr/bin/env python3
"""Executed ARM instructions per control tick: boot a tick-cost image in QEMU with the insn_window plugin, count every app_step call.

Usage (make tick-cost / make tick-cost-record run this):
  tick_cost.py --plugin build/qemu-plugin/insn_window.so \
      --build float=build/stm32f4/tickcost.elf --build fixed=build/stm32f4/tickcost-fixed.elf \
      [--size build/stm32f4/firmware.elf ...] [--record tests/firmware/board/stm32f4/tick_cost.json]
The window [start, stop) is app_step's first instruction up to the instruction after each
`bl app_step` in the image, so a count is one whole app_step call (observer, feedback, servo
shaping, safety, telemetry assembly, and any interrupt taken meanwhile). A second run counts
each whole tickcost_tick call the same way: the tick as main.c runs it, with the link layer's
decoding and HMAC checks of the tick's signed frames, acks, status and telemetry framing, the
USART ring and its interrupts, and the gain entries the image sends while armed (refused by
the link before authentication), its bytes delivered at the link's line rate. The image prints
"tickcost armed window=A..B upload=C..D dropped=0 inbox_max=N" when its loop stayed armed from
call A to call B, the link refused every gain entry, none reached the core and the link took
every byte the line delivered (the line does not wait: a byte the inbox has no room for is
lost, and the image fails); calls C..D carried the entries' bytes, N is the inbox's peak [bytes].
"""

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from aeroctl.target import qemu_command

QEMU_TIMEOUT_S = 60
SYMBOL = "app_step"
TICK_SYMBOL = "tickcost_tick"
CORE_HZ = 168e6


class TickCostError(Exception):
    """A measurement that could not be made (missing tool, image refused, not armed)."""


def _run(cmd):
    try:
        return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    except FileNotFoundError:
        raise TickCostError(f"{cmd[0]} not installed") from None
    except subprocess.CalledProcessError as e:
        raise TickCostError(f"{' '.join(cmd)} failed: {e.stderr.strip()}") from None


def window_addrs(elf, symbol=SYMBOL):
    """(entry address, [return sites]) of every direct call of `symbol` in the ELF."""
    entry = None
    for line in _run(["arm-none-eabi-nm", str(elf)]).splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == symbol and parts[1] in "Tt":
            entry = int(parts[0], 16) & ~1
    if entry is None:
        raise TickCostError(f"{elf}: no symbol {symbol}")
    stops = []
    prev_is_call = False
    insn = re.compile(r"^\s*([0-9a-f]+):\s")
    for line in _run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(elf)]).splitlines():
        m = insn.match(line)
        if not m:
            continue
        if prev_is_call:
            stops.append(int(m.group(1), 16))
        prev_is_call = re.search(rf"\tbl\t[0-9a-f]+ <{re.escape(symbol)}>", line) is not None
    if not stops:
        raise TickCostError(f"{elf}: no call of {symbol}")
    return entry, stops


def measure(elf, plugin, timeout_s=QEMU_TIMEOUT_S, symbol=SYMBOL):
    """Run the image once counting `symbol`'s calls; returns {"counts": [...per call], "window": (a, b), "armed": bool}."""
    elf, plugin = Path(elf), Path(plugin)
    for f in (elf, plugin):
        if not f.is_file():
            raise TickCostError(f"{f} missing (make tick-cost builds it)")
    entry, stops = window_addrs(elf, symbol)
    with tempfile.TemporaryDirectory(prefix="tickcost") as tmp:
        out, serial = Path(tmp) / "counts.txt", Path(tmp) / "usart1.txt"
        args = ",".join([f"{plugin.resolve()}", f"start={entry:#x}"] + [f"stop={s:#x}" for s in stops] + [f"out={out}"])
        cmd = qemu_command(elf, timeout_s=timeout_s, serial_file=serial, plugin=args)
        try:
            p = subprocess.run(cmd, capture_output=True, text=True)
        except FileNotFoundError:
            raise TickCostError("timeout or qemu-system-arm not installed") from None
        text = serial.read_text(errors="replace") if serial.exists() else ""
        lines = out.read_text().splitlines() if out.exists() else []
    if p.returncode == 124:
        raise TickCostError(f"{elf.name}: QEMU timed out after {timeout_s} s")
    m = re.search(
        r"tickcost (armed|NOT-ARMED) window=(\d+)\.\.(\d+) upload=(\d+)\.\.(\d+) dropped=(\d+) inbox_max=(\d+)", text
    )
    if p.returncode != 0 or not m or m.group(1) != "armed":
        raise TickCostError(
            f"{elf.name}: exit {p.returncode}, link said {text.strip()!r}, qemu said {p.stderr.strip()!r}"
        )
    counts = [int(x) for x in lines if x.isdigit()]
    a, b = int(m.group(2)), int(m.group(3))
    if len(counts) < b:
        raise TickCostError(f"{elf.name}: {len(counts)} {symbol} calls counted, need {b}")
    return {
        "counts": counts,
        "window": (a, b),
        "upload": (int(m.group(4)), int(m.group(5))),
        "dropped": int(m.group(6)),
        "inbox_max": int(m.group(7)),
        "armed": True,
    }


def summarize(run):
    a, b = run["window"]
    w = run["counts"][a:b]
    return {
        "window_calls": [a, b],
        "armed_mean": round(statistics.fmean(w), 1),
        "armed_median": int(statistics.median(w)),
        "armed_min": min(w),
        "armed_max": max(w),
        "disarmed_median": int(statistics.median(run["counts"][10 : a - 10])),
    }


def image_size(elf):
    """Flash (text + data) and static RAM (data + bss) of an ELF, from arm-none-eabi-size."""
    line = _run(["arm-none-eabi-size", "-B", str(elf)]).splitlines()[1].split()
    text, data, bss = (int(x) for x in line[:3])
    return {"text": text, "data": data, "bss": bss, "flash_bytes": text + data, "ram_bytes": data + bss}


def worst_stack(su_files, n=5):
    """Largest per-function frames from -fstack-usage (.su lines: file:line:col:name\\tbytes\\tkind)."""
    rows = []
    for f in su_files:
        for line in Path(f).read_text().splitlines():
            parts = line.split("\t")
            if len(parts) == 3:
                rows.append((int(parts[1]), parts[0].rsplit(":", 1)[-1], parts[2]))
    rows = sorted(set(rows), key=lambda r: (-r[0], r[1]))[:n]
    return [{"function": name, "bytes": b, "kind": kind} for b, name, kind in rows]


def worst_stack_path(ci_files, root="main"):
    """Deepest stack from `root` through the GCC call graphs (-fcallgraph-info=su .ci files).

    Returns {"bytes", "path", "unknown"}: the frame sum along the deepest call chain, the
    chain, and callees without a frame size (library code built without -fcallgraph-info,
    or indirect calls), which count as 0 and are listed so the figure is read as a bound
    of our own code only. A cycle (recursion) raises TickCostError."""
    node = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?(?:\\n(\d+) bytes \((\w+)[^)]*\))?" ?')
    edge = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
    frames, calls = {}, {}
    for f in ci_files:
        for line in Path(f).read_text().splitlines():
            m = node.match(line)
            if m and m.group(2) is not None:
                frames[m.group(1)] = int(m.group(2))
            m = edge.match(line)
            if m:
                calls.setdefault(m.group(1), set()).add(m.group(2))
    unknown, memo, active = set(), {}, set()

    def deepest(fn):
        if fn in memo:
            return memo[fn]
        if fn in active:
            raise TickCostError(f"recursion through {fn}: no static stack bound")
        active.add(fn)
        if fn not in frames:
            unknown.add(fn)
        best = (0, [])
        for callee in sorted(calls.get(fn, ())):
            d = deepest(callee)
            if d[0] > best[0]:
                best = d
        active.discard(fn)
        memo[fn] = (frames.get(fn, 0) + best[0], [fn] + best[1])
        return memo[fn]

    total, path = deepest(root)
    return {"root": root, "bytes": total, "path": path, "unknown_callees": sorted(unknown)}


EXC_FRAME_BYTES = 104  # Cortex-M4F exception entry with FP context: 8 + 18 words
HANDLERS = (
    "SysTick_Handler",
    "USART1_IRQHandler",
    "USART2_IRQHandler",
    "USART3_IRQHandler",
    "HardFault_Handler",
    "NMI_Handler",
)


def stack_bound(ci_files):
    """Conservative worst-case stack: deepest path from main, plus every handler nested on
    top of it once (as if all priorities differed), each with its exception frame."""
    main_path = worst_stack_path(ci_files, "main")
    handlers = {h: worst_stack_path(ci_files, h)["bytes"] + EXC_FRAME_BYTES for h in HANDLERS}
    return {
        "main": main_path,
        "handlers_with_frame": handlers,
        "bound_bytes": main_path["bytes"] + sum(handlers.values()),
    }


def qemu_version():
    return _run(["qemu-system-arm", "--version"]).splitlines()[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plugin", required=True)
    ap.add_argument("--build", action="append", default=[], metavar="NAME=ELF", required=True)
    ap.add_argument("--size", action="append", default=[], metavar="ELF")
    ap.add_argument("--su", nargs="*", default=[], help=".su files (largest frames)")
    ap.add_argument("--ci", nargs="*", default=[], help=".ci call graphs (deepest stack from main)")
    ap.add_argument("--record", metavar="JSON", help="write the figures to this file")
    args = ap.parse_args(argv)
    result = {
        "how": "make tick-cost (prints) / make tick-cost-record (rewrites this file)",
        "unit": "executed ARM instructions per app_step call, and per whole tick with the link "
        "(tick_with_link: tickcost_tick) (QEMU TCG plugin, -icount)",
        "qemu": qemu_version(),
        "builds": {},
        "size": {},
    }
    try:
        for spec in args.build:
            name, _, elf = spec.partition("=")
            if not elf:
                raise TickCostError(f"--build wants NAME=ELF, got {spec!r}")
            s = summarize(measure(elf, args.plugin))
            s["elf"] = elf
            tick_run = measure(elf, args.plugin, symbol=TICK_SYMBOL)
            t = summarize(tick_run)
            u0, u1 = tick_run["upload"]
            t["gain_upload_calls"] = [u0, u1]
            t["gain_upload_max"] = max(tick_run["counts"][u0:u1])
            t["rx_bytes_dropped"] = tick_run["dropped"]
            t["inbox_peak_bytes"] = tick_run["inbox_max"]
            s["tick_with_link"] = t
            result["builds"][name] = s
            print(
                f"{name:6s} {Path(elf).name}: armed app_step mean {s['armed_mean']} insns "
                f"(median {s['armed_median']}, min {s['armed_min']}, max {s['armed_max']}; "
                f"disarmed {s['disarmed_median']}) over calls {s['window_calls'][0]}.."
                f"{s['window_calls'][1]}"
            )
            print(
                f"{name:6s} whole armed tick with link traffic: mean {t['armed_mean']}, median "
                f"{t['armed_median']}, worst {t['armed_max']} insns (~{t['armed_max'] / CORE_HZ * 1e6:.0f} us "
                f"at 168 MHz, 1 insn/cycle, of the 1000 us tick); worst tick of a gain upload attempt "
                f"(refused while armed, calls {u0}..{u1}): {t['gain_upload_max']} insns; bytes lost "
                f"{t['rx_bytes_dropped']}, inbox peak {t['inbox_peak_bytes']} B"
            )
        for elf in args.size:
            sz = image_size(elf)
            result["size"][Path(elf).name] = sz
            print(
                f"size   {Path(elf).name}: flash {sz['flash_bytes']} B, static RAM "
                f"{sz['ram_bytes']} B (text {sz['text']}, data {sz['data']}, bss {sz['bss']})"
            )
        if args.su:
            result["stack_largest_frames"] = worst_stack(args.su)
            for r in result["stack_largest_frames"]:
                print(f"stack  {r['bytes']:6d} B  {r['kind']:8s} {r['function']}")
        if args.ci:
            b = stack_bound(args.ci)
            w = b["main"]
            result["stack_worst_case"] = b
            print(f"stack  deepest from main: {w['bytes']} B via {' > '.join(w['path'])}")
            print(f"stack  no frame size (counted 0): {', '.join(w['unknown_callees']) or 'none'}")
            print(f"stack  + handlers {b['handlers_with_frame']}: bound {b['bound_bytes']} B")
    except (TickCostError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if args.record:
        Path(args.record).write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
        print(f"recorded {args.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
