#!/usr/bin/env python3
"""Processor-in-the-loop and budgets of the C core on a Cortex-M4F (qemu mps2-an386).

    pil.py check  [--build DIR]            short golden vectors: x86 == board, budgets
    pil.py drive  [--build DIR] [--hours]  a long highway drive through the board (bench)

Both run port/pil/pil_runner.c twice on the same vector file, as the x86 reference
(build/pil_runner_host, the cffi extension's flags) and on the emulated board
(build/pil_runner.elf under qemu-system-arm with semihosting), and compare the two
output files byte for byte: every r, T, Tn, valid, alarm, diagnosis, DTC of every
system at every step, every sample and counter of the sampler. A difference is
reported with the record, system, field and both bit patterns; no tolerance exists.

Budgets: flash from the map files of the budget images (budget_main.c), RAM from the
state sizes and the worst-case stack (gcc's call graph with stack sizes, and the stack
painted on the board), Thumb-2 instructions per step from SysTick under qemu -icount
(one instruction per ns; the runner calibrates ticks against a counted loop), beside
x86 instructions per step from callgrind on the same vectors when valgrind is present.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PORT = HERE.parent
ROOT = PORT.parent
sys.path.insert(0, str(HERE))

N_TESTS = int(re.search(r"#define HD_MAX_TESTS (\d+)", (ROOT / "csrc" / "hd_ids.h").read_text()).group(1))
N_SLOT = 20  # HD_CAN_DEFAULT_N_SLOT: the vectors' sampler runs on the default CAN table
OUT_FIELDS = [f"{q}[{i}]" for q in ("r", "T", "Tn") for i in range(N_TESTS)] + [
    "valid", "alarm", "diag", "diag_status", "dtc"]
STATS_HEAD = ["frames_in", "frames_used", "frames_other", "unknown_ids", "bad_dlc", "bad_checksum",
              "bad_time", "error_frames", "late_frames", "restarts", "samples"]
QEMU = ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-icount", "shift=0,align=off,sleep=off",
        "-semihosting-config", "enable=on,target=native", "-nographic", "-monitor", "none", "-serial", "none"]
GOAL = {"flash": 24 * 1024, "ram": 4 * 1024, "insn": 6000}


class PilError(Exception):
    pass


# ---- running ------------------------------------------------------------------------------
def run_host(build: Path, vec: Path, out: Path) -> str:
    args = [str(build / "pil_runner_host"), str(vec), str(out)]
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != 0:
        raise PilError(f"x86 runner failed ({p.returncode}): {p.stdout.strip()} {p.stderr.strip()}")
    return p.stdout


def run_board(build: Path, vec: Path, out: Path, timeout: float = 3600.0) -> str:
    with tempfile.TemporaryDirectory(prefix="hd-pil-") as d:
        os.symlink(vec.resolve(), Path(d) / "vectors.bin")
        p = subprocess.run([*QEMU, "-kernel", str((build / "pil_runner.elf").resolve())], cwd=d,
                           capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            what = "a fault on the board (exit 99)" if p.returncode == 99 else f"exit {p.returncode}"
            raise PilError(f"board run failed: {what}: {p.stdout.strip()[-500:]} {p.stderr.strip()[-500:]}")
        shutil.move(str(Path(d) / "outputs.bin"), out)
    return p.stdout


# ---- comparing ----------------------------------------------------------------------------
def first_difference(a: Path, b: Path, chunk: int = 1 << 22) -> int | None:
    """Byte offset of the first difference of two files (or of their lengths), None if equal."""
    off = 0
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            x, y = fa.read(chunk), fb.read(chunk)
            if x != y:
                n = min(len(x), len(y))
                for i in range(n):
                    if x[i] != y[i]:
                        return off + i
                return off + n
            if not x:
                return None
            off += len(x)


def describe(path: Path, off: int, other: Path) -> str:
    """Which record, system and field byte `off` of an output file belongs to."""
    import struct

    data = path.read_bytes()
    odata = other.read_bytes()
    if off < 16:
        return "the output header (systems or sizeof(hd_real) differ)"
    n_sys, real = struct.unpack_from("<II", data, 8)
    step_b = len(OUT_FIELDS) * 4
    pos, rec, n_slot = 16, 0, N_SLOT

    def field(base: int, names: list[str], sizes: list[int]) -> str:
        o = base
        for nm, sz in zip(names, sizes):
            if o <= off < o + sz:
                return f"{nm}: x86 {data[o:o + sz][::-1].hex()} board {odata[o:o + sz][::-1].hex()}"
            o += sz
        return "?"

    def steps_at(base: int, label: str) -> str | None:
        if base <= off < base + n_sys * step_b:
            s = (off - base) // step_b
            words = [4] * len(OUT_FIELDS)
            return f"{label}, system ds{s + 1}, " + field(base + s * step_b, OUT_FIELDS, words)
        return None

    while pos < len(data):
        tag = chr(data[pos])
        start = pos
        pos += 1
        if tag == "k":
            pos += 4 * n_sys
        elif tag == "m":
            pos += 4
        elif tag == "s":
            hit = steps_at(pos, f"step record {rec}")
            if hit:
                return hit
            pos += n_sys * step_b
        elif tag in "fe":
            n = struct.unpack_from("<i", data, pos + 4)[0]
            pos += 8
            for i in range(n):
                smp = 8 + 8 + 8 + 8 * n_slot + 12
                if pos <= off < pos + smp:
                    names = (["k", "t", "t_close"] + [f"value[{j}]" for j in range(n_slot)]
                             + ["valid", "stale", "window"])
                    sizes = [8] * (3 + n_slot) + [4] * 3
                    return f"sample {i} of frame record {rec}, " + field(pos, names, sizes)
                pos += smp
                hit = steps_at(pos, f"step of sample {i} of frame record {rec}")
                if hit:
                    return hit
                pos += n_sys * step_b
            if tag == "e":
                names = (STATS_HEAD + [f"received[{j}]" for j in range(16)]
                         + [f"lost[{j}]" for j in range(16)] + [f"invalid_values[{j}]" for j in range(256)])
                if pos <= off < pos + 8 * len(names):
                    return "sampler counters, " + field(pos, names, [8] * len(names))
                pos += 8 * len(names)
        else:
            return f"unknown output tag {tag!r} at byte {start}"
        if start <= off < pos:
            return f"record {rec} ({tag}) at byte {off}"
        rec += 1
    return f"past the end of the x86 output (byte {off}): the outputs have different lengths"


def compare(x86: Path, board: Path) -> None:
    off = first_difference(x86, board)
    if off is not None:
        raise PilError(f"x86 and board differ at byte {off}: {describe(x86, off, board)}")


# ---- budgets ------------------------------------------------------------------------------
def parse_board(text: str) -> dict:
    clock = dict(re.findall(r"clock .*?(\w+) (\d+)", text))
    m = re.search(r"spin_insn (\d+) spin_ticks (\d+)", text)
    e = re.search(r"empty_calls (\d+) empty_ticks (\d+)", text)
    if not (m and e):
        raise PilError(f"no clock calibration in the board's output: {text[:300]}")
    per_tick = int(m.group(1)) / int(m.group(2))
    overhead = int(e.group(2)) / int(e.group(1))
    res = {"insn_per_tick": per_tick, "overhead_ticks": overhead, "clock": clock}
    for what, sys_, calls, ticks, tmax, smax in re.findall(
            r"budget (\w+) (\d+) calls (\d+) ticks (\d+) ticks_max (\d+) stack_max (\d+)", text):
        calls, ticks = int(calls), int(ticks)
        key = f"ds{sys_}" if what == "step" else what
        res[key] = {"calls": calls,
                    "insn_mean": (ticks - overhead * calls) * per_tick / calls if calls else 0.0,
                    "insn_max": (int(tmax) - overhead) * per_tick, "stack_max": int(smax)}
    for k, b in res.items():
        if isinstance(b, dict) and b.get("stack_max", 0) >= 1024:
            raise PilError(f"{k}: the stack probe (1024 B below the caller) was used up: raise PROBE_BYTES")
    m = re.search(r"state_bytes (\d+) smp_state_bytes (\d+)", text)
    if m:
        res["state_bytes"], res["smp_state_bytes"] = int(m.group(1)), int(m.group(2))
    return res


def map_sizes(map_file: Path) -> dict[str, dict[str, int]]:
    """Bytes per input object in flash (.text, .rodata, .ARM.exidx, .data's load image) and RAM."""
    sizes: dict[str, dict[str, int]] = {}
    out_sec = None
    pending = None
    started = False
    for line in map_file.read_text().splitlines():
        if line.startswith("Linker script and memory map"):
            started = True
            continue
        if not started:
            continue
        m = re.match(r"^(\.[\w.]+)\s+0x[0-9a-f]+\s+0x[0-9a-f]+", line)
        if m:
            out_sec = m.group(1)
            continue
        m = re.match(r"^ (\.[\w.]+|COMMON)\s*$", line)
        if m:
            pending = m.group(1)
            continue
        m = re.match(r"^ (\.[\w.]+|COMMON)?\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$", line)
        if m and out_sec in (".text", ".ARM.exidx", ".data", ".bss"):
            name = m.group(1) or pending
            pending = None
            if name is None:
                continue
            size = int(m.group(3), 16)
            obj = m.group(4).strip()
            kind = "ram" if out_sec == ".bss" else "flash"
            if out_sec == ".data":
                sizes.setdefault(obj, {}).setdefault("ram", 0)
                sizes[obj]["ram"] += size
            sizes.setdefault(obj, {}).setdefault(kind, 0)
            sizes[obj][kind] += size
    return sizes


def group_of(obj: str) -> str:
    m = re.search(r"(hd_\w+)\.o$", obj)
    if m:
        return m.group(1)
    m = re.search(r"lib(\w+)\.a\((.+)\)", obj)
    if m:
        return f"lib{m.group(1)}"
    return Path(obj).stem


def flash_budget(build: Path) -> dict[str, dict[str, int]]:
    res = {}
    for image in ("systems", "node"):
        per: dict[str, dict[str, int]] = {}
        for obj, s in map_sizes(build / f"budget_{image}.map").items():
            g = group_of(obj)
            if g.startswith("budget_") or not (s.get("flash") or s.get("ram")):
                continue
            d = per.setdefault(g, {"flash": 0, "ram": 0})
            d["flash"] += s.get("flash", 0)
            d["ram"] += s.get("ram", 0)
        res[image] = per
    return res


def stack_budget(build: Path, system: str | None = None) -> dict[str, tuple[int, list[str]]]:
    """Worst-case stack of each entry point from gcc's -fcallgraph-info=su files. An
    indirect call (a test's residual or tracker, through the system table) is taken to
    reach any function of hd_ds*.c. Library leaf functions (memset, __aeabi_*) are not in
    the graph; the painted stack measured on the board includes them."""
    frame: dict[str, int] = {}
    edges: dict[str, set[str]] = {}
    where: dict[str, str] = {}
    for ci in sorted((build / "arm" / "f").glob("*.ci")):
        text = ci.read_text()
        for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            m = re.search(r"\\n(\d+) bytes \((\w+)", label)
            if m:
                frame[title] = int(m.group(1))
                where[title] = ci.stem
        for a, b in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(a, set()).add(b)
    indirect = {f for f, w in where.items() if (w == f"hd_{system}" if system else w.startswith("hd_ds"))}

    def worst(f: str, path: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in path:
            raise PilError(f"recursion in the call graph: {' -> '.join(path + (f,))}")
        best, best_path = 0, []
        for g in edges.get(f, ()):
            for h in (indirect if g == "__indirect_call" else {g}):
                s, p = worst(h, path + (f,))
                if s > best:
                    best, best_path = s, p
        return frame.get(f, 0) + best, [f] + best_path

    return {e: worst(e, ()) for e in ("hd_init", "hd_step", "hd_smp_init", "hd_smp_feed", "hd_smp_flush")
            if e in frame}


def callgrind(build: Path, vec: Path) -> float | None:
    """x86 instructions inside hd_step per call over the vector (all systems), or None."""
    if shutil.which("valgrind") is None:
        return None
    with tempfile.TemporaryDirectory(prefix="hd-cg-") as d:
        cg = Path(d) / "cg.out"
        p = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=hd_step",
                            f"--callgrind-out-file={cg}", str(build / "pil_runner_host"), str(vec),
                            str(Path(d) / "out.bin")],
                           capture_output=True, text=True)
        tot = re.search(r"^(?:summary|totals):\s+(\d+)", cg.read_text(), re.M) if cg.exists() else None
        steps = re.search(r"steps (\d+) frames \d+ samples (\d+)", p.stdout)
        if p.returncode != 0 or not (tot and steps):
            return None
        calls = (int(steps.group(1)) + int(steps.group(2)))
        return int(tot.group(1)) / calls  # per step of all systems together


def bench_board(build: Path) -> dict[str, dict[str, float]]:
    """Thumb-2 instructions per hd_step on csrc/test/scenario.h's drive (bench_board.c)."""
    p = subprocess.run([*QEMU, "-kernel", str(build / "bench_board.elf")], capture_output=True, text=True,
                       timeout=600)
    if p.returncode != 0:
        raise PilError(f"bench_board failed: exit {p.returncode} {p.stdout[-300:]}")
    m = re.search(r"spin_insn (\d+) spin_ticks (\d+)", p.stdout)
    per_tick = int(m.group(1)) / int(m.group(2))
    res: dict[str, dict[str, float]] = {}
    for sys_, mode, steps, ticks, tmax in re.findall(
            r"bench (\d+) (\w+) steps (\d+) ticks (\d+) ticks_max (\d+)", p.stdout):
        res.setdefault(f"ds{sys_}", {})[mode] = int(ticks) * per_tick / int(steps)
        res[f"ds{sys_}"][mode + "_max"] = int(tmax) * per_tick
    return res


def bench_x86(steps: int = 9600) -> dict[str, float]:
    """callgrind's x86 instructions per hd_step on the same drive (bench/bench_core.py)."""
    if shutil.which("valgrind") is None:
        return {}
    spec = importlib.util.spec_from_file_location("bench_core", ROOT / "bench" / "bench_core.py")
    bc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bc)
    with tempfile.TemporaryDirectory(prefix="hd-bench-") as d:
        exe = bc.build(Path(d), False)
        return {f"ds{i}": bc.instructions(exe, i, steps, False, Path(d))[0] for i in range(1, 4)}


# ---- reports ------------------------------------------------------------------------------
def label(key: str) -> str:
    """The name of the system of a "ds<id>" key of the board's output (the id is HD_SYS_x,
    the declaration's id: ds2i is 4, ds4 is 5)."""
    try:
        from hybridiag.systems import all_specs
    except ImportError:
        return key
    names = {f"ds{s.id}": s.name for s in all_specs()}
    return names.get(key, key)


def report(board: dict, flash: dict, stack: dict, x86_all: float | None, sizes: dict,
           per_system_stack: dict[str, tuple[int, list[str]]]) -> list[str]:
    lines = []
    systems = sorted(k for k in board if re.fullmatch(r"ds\d+", k))
    lines.append("Thumb-2 instructions per 12.5 ms step (qemu -icount, SysTick; "
                 f"{board['insn_per_tick']:.0f} instructions per tick, max +-{board['insn_per_tick']:.0f}):")
    for s in systems:
        b = board[s]
        lines.append(f"  {label(s):8} mean {b['insn_mean']:7.0f}  max {b['insn_max']:7.0f}  "
                     f"over {b['calls']} steps")
    a = board["all"]
    tail = f"   (x86 callgrind, same vectors: {x86_all:.0f})" if x86_all else ""
    lines.append(f"  {'all':8} mean {a['insn_mean']:7.0f}  max {a['insn_max']:7.0f}  "
                 f"every system through hd_step_all{tail}")
    if board.get("ch4", {}).get("calls"):
        b = board["ch4"]
        lines.append(f"  {'ds1-ds3':8} mean {b['insn_mean']:7.0f}  max {b['insn_max']:7.0f}  "
                     f"DS1-DS3 alone through hd_step_all, goal <= {GOAL['insn']}")
    if board.get("feed", {}).get("calls"):
        f = board["feed"]
        lines.append(f"  sampler  mean {f['insn_mean']:7.0f}  max {f['insn_max']:7.0f}  per frame "
                     f"(hd_smp_feed, {f['calls']} frames)")
    lines.append("Flash, bytes (text + rodata + data image; budget_main.c linked with --gc-sections):")
    sysd = flash["systems"]
    order = sorted(sysd, key=lambda g: (not g.startswith("hd_ds"), g))
    for g in order:
        lines.append(f"  {g:18} {sysd[g]['flash']:6d}")
    tot_sys = sum(v["flash"] for v in sysd.values())
    node = flash["node"]
    tot_node = sum(v["flash"] for v in node.values())
    lines.append(f"  {'systems, total':18} {tot_sys:6d}  goal <= {GOAL['flash']}")
    extra = {g: node[g]["flash"] - sysd.get(g, {"flash": 0})["flash"] for g in node}
    for g in sorted(extra):
        if extra[g]:
            lines.append(f"  + {g:16} {extra[g]:6d}  (CAN path)")
    lines.append(f"  {'with CAN path':18} {tot_node:6d}")
    st = max(stack["hd_step"][0], max(board[s]["stack_max"] for s in systems))
    ram_sys = sizes["state_bytes"] * len(systems)
    lines.append("RAM, bytes:")
    lines.append(f"  hd_state {sizes['state_bytes']} x {len(systems)} systems = {ram_sys}; "
                 "hd_input + hd_output on the caller's stack; no .data/.bss in the core")
    path = " > ".join(stack["hd_step"][1])
    painted = max(board[s]["stack_max"] for s in systems)
    lines.append(f"  stack of hd_step: {stack['hd_step'][0]} by the call graph ({path}), {painted} painted "
                 f"on the board; worst case taken: {st}")
    lines.append(f"  systems, total: {ram_sys + st}  goal <= {GOAL['ram']}")
    shared = sum(v["flash"] for g, v in sysd.items() if not g.startswith("hd_ds"))
    lines.append("Per system (flash of its own file, beside the shared core of "
                 f"{shared} B; RAM = its state + the worst-case stack of its hd_step):")
    for s_ in systems:
        st_s = max(per_system_stack.get(s_, (0, []))[0], board[s_]["stack_max"])  # painted sees libc leaves
        own = sysd.get("hd_" + label(s_), {"flash": 0})["flash"]
        lines.append(f"  {label(s_):8} flash {own:5d} (+{shared} shared)  "
                     f"RAM {sizes['state_bytes']} + {st_s} = {sizes['state_bytes'] + st_s}  "
                     f"(stack painted {board[s_]['stack_max']})")
    if "hd_smp_feed" in stack:
        lines.append(f"  CAN path: hd_smp_state {sizes['smp_state_bytes']}, stack of hd_smp_feed "
                     f"{stack['hd_smp_feed'][0]} worst case ({board['feed']['stack_max']} painted), plus the "
                     "caller's sample buffer (max_gap / Ts + 3 samples)")
    return lines


def cmd_check(a) -> int:
    import vectors

    build = Path(a.build).resolve()
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="hd-pil-") as d:
        vec = Path(d) / "ci.vec"
        w = vectors.ci_vectors(vec, seconds=a.seconds)
        steps = sum(len(op[1]) for op in w.ops if op[0] == "S")
        frames = sum(len(op[1]) for op in w.ops if op[0] == "F")
        print(f"golden vectors: {steps} input steps, {frames} frames ({vec.stat().st_size / 1e6:.1f} MB), "
              f"faults, noise, invalid spans, NaN/Inf bursts, restart, key-off/on, DM11")
        x86, brd = Path(d) / "x86.bin", Path(d) / "board.bin"
        run_host(build, vec, x86)
        t1 = time.time()
        text = run_board(build, vec, brd)
        t2 = time.time()
        compare(x86, brd)
        summary = re.search(r"pil records.*", text).group(0)
        print(f"PIL: board == x86 bit for bit, {x86.stat().st_size / 1e6:.1f} MB of outputs ({summary}); "
              f"board run {t2 - t1:.1f} s")
        board = parse_board(text)
        x86_all = callgrind(build, vec) if a.callgrind else None
    flash = flash_budget(build)
    stack = stack_budget(build)
    per_sys = {k: stack_budget(build, label(k))["hd_step"] for k in board if re.fullmatch(r"ds\d+", k)}
    for line in report(board, flash, stack, x86_all, board, per_sys):
        print(line)
    arm = bench_board(build)
    x86 = bench_x86() if a.x86 else {}
    print("Instructions per hd_step on csrc/test/bench_step.c's drive (9600 steps): Thumb-2 (qemu) "
          + ("beside x86 (callgrind)" if x86 else "(x86: valgrind not installed or --no-x86)"))
    tot_arm = tot_x86 = 0.0
    for s in sorted(k for k in arm if k != "ds0"):
        tot_arm += arm[s]["drive"]
        tot_x86 += x86.get(s, 0.0)
        tail = f"  x86 {x86[s]:6.0f}" if s in x86 else ""
        print(f"  {label(s):8} Thumb-2 {arm[s]['drive']:6.0f} (max {arm[s]['drive_max']:5.0f}, "
              "all inputs invalid "
              f"{arm[s]['invalid']:5.0f}){tail}")
    print(f"  {'sum':8} Thumb-2 {tot_arm:6.0f}" + (f"  x86 {tot_x86:6.0f}" if x86 else "")
          + "  (each system through its own hd_step)")
    together = arm.get("ds0", {})
    if together:
        print(f"  {'all':8} Thumb-2 {together['together']:6.0f} (max {together['together_max']:5.0f})  "
              "every system through hd_step_all, one front end")
        if "together_ch4" in together:
            ch4, ch4_max = together["together_ch4"], together["together_ch4_max"]
            print(f"  {'ds1-ds3':8} Thumb-2 {ch4:6.0f} (max {ch4_max:5.0f})"
                  f"  DS1-DS3 alone through hd_step_all  goal <= {GOAL['insn']}")
    print(f"port-check: done in {time.time() - t0:.0f} s")
    return 0


def cmd_drive(a) -> int:
    import vectors

    build = Path(a.build).resolve()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    vec = work / "drive.vec"
    t = time.time()
    vectors.drive_vectors(vec, seconds=a.hours * 3600.0)
    print(f"vectors: {a.hours:g} h highway drive as frames, {vec.stat().st_size / 1e6:.0f} MB, "
          f"written in {time.time() - t:.0f} s")
    x86, brd = work / "x86.bin", work / "board.bin"
    t = time.time()
    run_host(build, vec, x86)
    t1 = time.time()
    text = run_board(build, vec, brd)
    t2 = time.time()
    compare(x86, brd)
    print(f"x86 {t1 - t:.0f} s, board (qemu -icount) {t2 - t1:.0f} s: outputs identical "
          f"({brd.stat().st_size / 1e6:.0f} MB): {re.search(r'pil records.*', text).group(0)}")
    board = parse_board(text)
    names = {"all": "all (every system through hd_step_all)", "ch4": "ds1-ds3 (through hd_step_all)",
             "feed": "sampler (per frame)"}
    for s in sorted(k for k in board if re.fullmatch(r"ds\d+|all|ch4|feed", k)):
        b = board[s]
        print(f"  {names.get(s, label(s)):5} mean {b['insn_mean']:7.0f} max {b['insn_max']:7.0f} "
              f"instructions, stack {b['stack_max']} B")
    if not a.keep:
        for p in (vec, x86, brd):
            p.unlink()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check")
    c.add_argument("--build", default=str(PORT / "build"))
    c.add_argument("--seconds", type=float, default=75.0, help="length of each simulated drive")
    c.add_argument("--callgrind", action="store_true", help="x86 instructions on the golden vectors too")
    c.add_argument("--no-x86", dest="x86", action="store_false", help="skip callgrind on bench_step's drive")
    d = sub.add_parser("drive")
    d.add_argument("--build", default=str(PORT / "build"))
    d.add_argument("--hours", type=float, default=1.0)
    d.add_argument("--work", default=os.path.join(tempfile.gettempdir(), "hybridiag-pil-drive"))
    d.add_argument("--keep", action="store_true")
    a = ap.parse_args(argv)
    try:
        return cmd_check(a) if a.cmd == "check" else cmd_drive(a)
    except PilError as e:
        print(f"port-check: FAILED: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
