"""Fault-injection campaigns: fault x system x cycle x seed -> one results table.

Each job simulates one (cycle, fault, seed) once and diagnoses it with every requested
system whose fault list holds the fault (fault-free runs go to every system), so a
campaign costs one simulation per drive, not one per system.

Row semantics (issue 3; times in seconds after the onset):
- ``detected``: some test alarms at or after the onset;
- ``isolated``: ``dtc_<sys>`` confirms exactly the injected fault, at or after the onset,
  and never another (for a fault-free run: it never confirms anything);
- ``diagnosis``: ``dtc_<sys>`` at the end of the drive;
- ``false_alarms``: alarm onsets (rising edges, any test) before the onset, or all of
  them in a fault-free run;
- ``spurious_tests``: tests that alarmed after the onset though the fault is not in
  their signature;
- ``size_true``, ``size``, ``size_err``: the injected size, the system's estimate of
  it at the end of the drive (``size_<sys>_<fault>``, docs/sizes.md; NaN if it has
  none) and the error in % of the true size.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import params as _params
from .errors import InputError
from .systems import SYSTEMS

COLUMNS = [
    "system", "fault", "cycle", "seed", "detected", "t_detect", "isolated", "t_isolate",
    "diagnosis", "false_alarms", "spurious_tests", "size_true", "size", "size_err",
]


@dataclass(frozen=True)
class Job:
    cycle: str
    fault: str  # "none" for a fault-free run
    seed: int
    systems: tuple[str, ...]
    duration: float | None = None
    plot_dir: str | None = None
    machine: str = "dc"  # the simulator's machine: the systems' declared one (ds4: map)
    bus_timing: str | None = None  # None: the plant's samples; real/burst: frames through the C sampler


def system_faults(system: str) -> tuple[str, ...]:
    from .runtime import Diagnoser

    return tuple(Diagnoser(system).faults)


MAX_SEEDS = 10_000


def plan(systems: Sequence[str], cycles: Sequence[str], seeds: Iterable[int],
         faults: Sequence[str] | None = None, duration: float | None = None,
         plot_dir: str | None = None, bus_timing: str | None = None) -> list[Job]:
    """The jobs of a campaign, one per (cycle, fault, seed, machine): a system is
    simulated with the machine its declaration names (ds4: the map machine)."""
    from .systems import spec

    per_fault: dict[tuple[str, str], list[str]] = {}
    for s in systems:
        m = spec(s).machine
        per_fault.setdefault(("none", m), []).append(s)
        for f in system_faults(s):
            if faults is None or f in faults:
                per_fault.setdefault((f, m), []).append(s)
    if faults is not None:
        known = {f for f, _ in per_fault}
        unknown = [f for f in faults if f != "none" and f not in known]
        if unknown:
            raise InputError(f"fault(s) {', '.join(unknown)} not monitored by {', '.join(systems)}")
        per_fault = {k: v for k, v in per_fault.items() if k[0] in faults or k[0] == "none"}
    seeds = list(seeds)
    return [
        Job(c, f, seed, tuple(sy), duration, plot_dir if seed == seeds[0] else None, m, bus_timing)
        for c in cycles for (f, m), sy in per_fault.items() for seed in seeds
    ]


def _rising(a: np.ndarray) -> np.ndarray:
    """Indices where a boolean array turns True."""
    a = a.astype(bool)
    prev = np.concatenate(([False], a[:-1]))
    return np.flatnonzero(a & ~prev)


def evaluate(verdicts: pd.DataFrame, system: str, fault: str, t0: float,
             signature: pd.DataFrame, size_true: float = math.nan) -> dict:
    """One campaign row from a verdict table (the columns of ``Diagnoser.run``)."""
    t = verdicts["t"].to_numpy()
    tests = list(signature.index)
    after = t >= t0 if fault != "none" else np.ones_like(t, dtype=bool)
    before = ~after if fault != "none" else np.ones_like(t, dtype=bool)

    false_alarms = 0
    first_alarm = math.inf
    spurious = []
    for test in tests:
        alarm = verdicts[f"alarm_{system}_{test}"].to_numpy(dtype=bool)
        onsets = _rising(alarm)
        false_alarms += int(np.count_nonzero(before[onsets])) if fault != "none" else len(onsets)
        if fault != "none":
            hit = np.flatnonzero(alarm & after)
            if hit.size:
                first_alarm = min(first_alarm, t[hit[0]])
                if not signature.loc[test, fault]:
                    spurious.append(test)

    dtc = verdicts[f"dtc_{system}"].astype(str).to_numpy()
    confirmed: set[str] = set()
    for d in np.unique(dtc):
        confirmed.update(x for x in d.split("|") if x)
    row = {
        "system": system, "fault": fault, "detected": False, "t_detect": math.nan,
        "isolated": False, "t_isolate": math.nan, "diagnosis": dtc[-1] if dtc.size else "",
        "false_alarms": false_alarms, "spurious_tests": "|".join(spurious),
        "size_true": float(size_true), "size": math.nan, "size_err": math.nan,
    }
    col = f"size_{system}_{fault}"
    if fault != "none" and col in verdicts:
        est = verdicts[col].to_numpy(dtype=np.float64)
        ok = np.flatnonzero(np.isfinite(est))
        if ok.size:
            row["size"] = float(est[ok[-1]])
            if math.isfinite(size_true) and size_true != 0.0:
                row["size_err"] = 100.0 * (row["size"] - size_true) / abs(size_true)
    if fault == "none":
        row["detected"] = false_alarms > 0
        row["isolated"] = not confirmed
        return row
    if math.isfinite(first_alarm):
        row["detected"] = True
        row["t_detect"] = float(first_alarm - t0)
    if confirmed == {fault}:
        named = np.flatnonzero(np.char.find(dtc.astype(str), fault) >= 0)
        # dtc entries are '|'-joined names; make sure we matched a whole name
        for i in named:
            if fault in dtc[i].split("|"):
                # a DTC confirmed before the onset is a false one, not an isolation
                row["isolated"] = bool(t[i] >= t0)
                row["t_isolate"] = float(t[i] - t0) if t[i] >= t0 else math.nan
                break
    return row


def run_job(job: Job) -> list[dict]:
    from .runtime import Diagnoser
    from .sim import Fault, simulate

    p = _params.load()
    t0 = float(p["faults"]["size"]["t_onset"])
    # chapter 6 sizes on the map machine (6.6), Table 4.1 on the DC machine
    sizes = p["faults"]["size_map"] if job.machine == "map" else p["faults"]["size"]
    faults = [] if job.fault == "none" else [Fault(job.fault, float(sizes[job.fault]), t0)]
    df = simulate(job.cycle, faults=faults, seed=job.seed, noise=True, duration=job.duration,
                  machine=job.machine)
    if job.bus_timing is not None:  # as the ECU node samples it: frames, bus timing, C sampler
        from .nodes.plant import sample_drive

        df = sample_drive(df, job.seed, job.bus_timing)
    rows = []
    for system in job.systems:
        d = Diagnoser(system)
        v = d.run(df)
        if "t" not in v:
            v.insert(0, "t", df["t"].to_numpy())
        row = evaluate(v, system, job.fault, t0, d.signature,
                       float(sizes[job.fault]) if job.fault != "none" else math.nan)
        row.update(cycle=job.cycle, seed=job.seed)
        rows.append(row)
        if job.plot_dir:
            from .plots import plot_test_quantities

            out = Path(job.plot_dir) / f"{system}_{job.cycle}_{job.fault}.png"
            from .plots import title_of

            size = float(p["faults"]["size"][job.fault]) if job.fault != "none" else None
            plot_test_quantities(v, system, out, fault=job.fault, t0=t0 if job.fault != "none" else None,
                                 title=title_of(system, job.fault if job.fault != "none" else "", size,
                                                job.cycle, job.seed, f"onset {t0:g} s" if size else None))
    return rows


def run_campaign(jobs: list[Job], n_jobs: int = 1, progress: bool = True) -> pd.DataFrame:
    """Run the jobs (in parallel processes when n_jobs > 1) and return the table."""
    from tqdm import tqdm

    rows: list[dict] = []
    bar = tqdm(total=len(jobs), desc="campaign", unit="run", disable=not progress)
    if n_jobs <= 1:
        for j in jobs:
            rows.extend(run_job(j))
            bar.update()
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=n_jobs) as ex:
            futs = [ex.submit(run_job, j) for j in jobs]
            for fut in as_completed(futs):
                rows.extend(fut.result())
                bar.update()
    bar.close()
    out = pd.DataFrame(rows, columns=COLUMNS)
    order = {s: i for i, s in enumerate(SYSTEMS)}
    out["_s"] = out["system"].map(order)
    out = out.sort_values(["_s", "cycle", "fault", "seed"]).drop(columns="_s").reset_index(drop=True)
    return out


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per system, cycle and fault: runs, detected, isolated, median times, false alarms."""
    g = table.groupby(["system", "cycle", "fault"], sort=False)
    return g.agg(
        runs=("seed", "size"), detected=("detected", "sum"), isolated=("isolated", "sum"),
        t_detect_median=("t_detect", "median"), t_isolate_median=("t_isolate", "median"),
        false_alarms=("false_alarms", "sum"),
    ).reset_index()


THESIS_OUTCOMES = {
    "ds1": "all 5 isolated within seconds (FTP75); highway only while the EM is used",
    "ds2": "all 5 isolated; T4 also reacts to f_pe after 870 s",
    "ds3": "5 of 7 isolated within 100 s; f_em_ka (T6 silent) and f_em_R (T4 silent) not",
    "ds2i": "ICDS (5.4.2, FTP75, noise 0.01 on all sensors): all 5 isolated; the MCDS 4 of 5",
}


def markdown(table: pd.DataFrame) -> str:
    """The campaign per system and cycle as a Markdown table, for the README."""
    lines = [
        "| system | cycle | faults isolated in every seed | per fault: runs isolated, median t_isolate [s] "
        "| fault-free runs with a false alarm | runs with a spurious test |",
        "|---|---|---|---|---|---|",
    ]
    for (s, c), g in table.groupby(["system", "cycle"], sort=False):
        f = g[g.fault != "none"]
        per, n_all = [], 0
        for fault, h in f.groupby("fault", sort=True):
            k = int(h.isolated.sum())
            n_all += k == len(h)
            med = h.t_isolate.median()
            per.append(f"{fault} {k}/{len(h)}" + (f", {med:.0f}" if pd.notna(med) else ""))
        free = g[g.fault == "none"]
        fa = int((free.false_alarms > 0).sum())
        spur = int(f.spurious_tests.fillna("").astype(str).str.len().gt(0).sum())
        lines.append(f"| {s} | {c} | {n_all} of {f.fault.nunique()} | {'; '.join(per)} "
                     f"| {fa} of {len(free)} | {spur} of {len(f)} |")
    return "\n".join(lines)


def size_markdown(table: pd.DataFrame) -> str:
    """The size estimates per system and fault over every run that has one, as a
    Markdown table (docs/sizes.md): |error| in % of the true size, mean and max, per cycle."""
    f = table[table.fault != "none"]
    cycles = list(dict.fromkeys(f.cycle))
    head = "| system | fault | true size | " + " | ".join(
        f"{c}: runs with an estimate, mean / max error [%]" for c in cycles) + " | all runs: mean / max [%] |"
    lines = [head, "|---|---|---|" + "---|" * (len(cycles) + 1)]
    for (s, fault), g in f.groupby(["system", "fault"], sort=False):
        cells = []
        for c in cycles:
            h = g[g.cycle == c]
            e = h.size_err.abs().dropna()
            cells.append(f"{len(e)}/{len(h)}" + (f", {e.mean():.2f} / {e.max():.2f}" if len(e) else ", none"))
        e = g.size_err.abs().dropna()
        cells.append(f"{e.mean():.2f} / {e.max():.2f}" if len(e) else "none")
        true = g.size_true.dropna()
        lines.append(f"| {s} | {fault} | {true.iloc[0]:g} | " + " | ".join(cells) + " |" if len(true)
                     else f"| {s} | {fault} | | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _csv_list(text: str, allowed: Sequence[str], what: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        raise InputError(f"unknown {what} {', '.join(bad) or repr(text)} (choose from {', '.join(allowed)})")
    return items


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycle", default="ftp75",
                   help="built-in cycles, comma-separated: ftp75, highway (the tuning cycles), "
                        "longhaul, wltc (held out)")
    p.add_argument("--systems", default="ds1,ds2,ds3", help="comma-separated systems")
    p.add_argument("--faults", default=None, help="limit to these faults (comma-separated)")
    p.add_argument("--seeds", type=int, default=1, help="evaluation seeds 0..N-1 (default 1)")
    p.add_argument("--seed-base", type=int, default=0, help="first seed (tuning uses other seeds)")
    p.add_argument("--duration", type=float, default=None, help="simulate only the first S seconds")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes")
    p.add_argument("--plot", metavar="DIR", default=None, help="thesis-style figures of seed 0")
    p.add_argument("--bus-timing", choices=("none", "burst", "real"), default="none",
                   help="none: diagnose the plant's samples (default); burst/real: its CAN frames with "
                        "that timing through the C sampler, as the ECU node sees them")
    p.add_argument("--out", required=True, help="results table, .csv or .parquet")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from .signals import FAULTS
    from .sim.cycle import BUILTIN

    cycles = _csv_list(args.cycle, tuple(BUILTIN), "cycle")
    systems = _csv_list(args.systems, SYSTEMS, "system")
    faults = _csv_list(args.faults, ("none",) + FAULTS, "fault") if args.faults else None
    from .validate import count, in_range

    # a campaign plans every run before it starts: keep the plan a size one machine runs
    count(args.seeds, "--seeds", 1, MAX_SEEDS)
    count(args.seed_base, "--seed-base", 0, 2**31 - 1 - args.seeds)
    if args.duration is not None:
        in_range(args.duration, "--duration", 0.0, 1e6, lo_open=True, unit="s")
    count(args.jobs, "--jobs", 1, 1024)
    out = Path(args.out)
    from .formats.registry import TABLE_SUFFIXES, check_output

    check_output(out, TABLE_SUFFIXES, "--out")
    if args.plot:
        _plot_dir(args.plot)
    from .nodes.options import warn_timing

    warn_timing(systems, getattr(args, "bus_timing", "none"))
    jobs = plan(systems, cycles, range(args.seed_base, args.seed_base + args.seeds), faults,
                args.duration, args.plot,
                None if getattr(args, "bus_timing", "none") == "none" else args.bus_timing)
    table = run_campaign(jobs, n_jobs=min(args.jobs, len(jobs)), progress=not args.quiet)
    from .formats.outfile import replacing

    with replacing(out, "--out") as tmp:
        if out.suffix == ".csv":
            table.to_csv(tmp, index=False)
        else:
            table.to_parquet(tmp, index=False)
    with pd.option_context("display.width", 160, "display.max_rows", 200):
        print(summary(table).to_string(index=False))
    print(f"wrote {len(table)} rows to {out}")
    return 0


def _plot_dir(path: str) -> None:
    """The figures' folder: made if missing, but only inside a folder that exists (a typo
    must not make a tree of folders), and checked writable before the campaign runs."""
    from .formats.outfile import check_output

    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"--plot {path} is not a directory")
    if not d.exists():
        parent = d.absolute().parent
        if not parent.is_dir():
            raise InputError(f"--plot {path}: directory {parent} does not exist")
        try:
            d.mkdir()
        except OSError as e:
            raise InputError(f"--plot {path}: cannot create it: {e.strerror or e}") from None
    check_output(d / "probe.png", (".png",), "--plot")
