"""Fault-free long drives on fresh seeds: no false alarm, no DTC, for ds1, ds2, ds3 (or ds4).

    nice -n 10 python bench/bench_long_drives.py [--seeds 60-69] [--soak-seeds 72,73]
                                                 [--highway-seeds 70,71] [--wltc-seeds 74-79]
                                                 [--bus-timing real] [--systems ds1,ds2,ds3]
                                                 [--jobs 2]

Drives (noise on, no fault):
- ``4xftp75``: FTP75 four times back to back (each from standstill to standstill,
  7 500 s), one drive per seed of --seeds;
- ``longhaul10h``: the first 10 h of the held-out ``longhaul`` cycle (7.0 h of driving,
  stops up to 2 h), one per seed of --soak-seeds;
- ``highway10h``: the ``highway`` cycle repeated up to 10 h, one per --highway-seeds;
- ``4xwltc``: the held-out ``wltc`` cycle four times back to back (7 204 s), one per
  --wltc-seeds.
The seeds default to 60-79, which no tuning (1000-1009, ds4 100-199, DS3 T7 100-129) and
no evaluation (0-9, DS3 20-29) uses; 40-49 are spent (they decided a design). The CUSUM
parameters are params.toml's: nothing here is tuned. --systems ds4 simulates the map
machine (ds4's declared one); the systems of one run must share their machine. An empty
seed list ('') leaves that drive out.
--bus-timing real|burst puts each drive on the CAN bus first (the plant's frames with that
timing through the C sampler, tools/tune_cusum.py's through_bus), as the ECU sees it;
none diagnoses the plant's own samples.

Prints one Markdown row per system and drive: seeds, the largest Tn of each test over
the drives, the runs with an alarm and the alarm onsets (campaign.evaluate's count),
the runs with a confirmed DTC, and the CPU time per drive (simulation + all systems).
A 10 h drive holds its 2.88 M-sample table in memory (about 2.4 GB per job at peak).
"""

from __future__ import annotations

import argparse
import importlib.util
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS = ("ds1", "ds2", "ds3")
TEN_HOURS = 36000.0


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if part.strip():
            a, _, b = part.partition("-")
            out.extend(range(int(a), int(b or a) + 1))
    return out


def repeated(name: str, times: int) -> pd.DataFrame:
    """The cycle ``name`` driven ``times`` times back to back, 1 s apart at each joint."""
    from hybridiag.sim import load_cycle

    c = load_cycle(name)
    period = float(c["time_s"].iloc[-1] - c["time_s"].iloc[0]) + 1.0
    parts = [c.assign(time_s=c["time_s"] - c["time_s"].iloc[0] + i * period) for i in range(times)]
    return pd.concat(parts, ignore_index=True)


def drive(name: str) -> tuple[object, float | None]:
    """The cycle and duration of a named drive."""
    if name == "4xftp75":
        return repeated("ftp75", 4), None
    if name == "longhaul10h":
        return "longhaul", TEN_HOURS
    if name == "highway10h":
        return repeated("highway", 7), TEN_HOURS
    if name == "4xwltc":
        return repeated("wltc", 4), None
    raise ValueError(name)


def through_bus(df: pd.DataFrame, seed: int, bus_timing: str) -> pd.DataFrame:
    """The tuner's own path onto the bus and through the sampler (one definition)."""
    spec = importlib.util.spec_from_file_location("tune_cusum", ROOT / "tools" / "tune_cusum.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.through_bus(df, seed, None if bus_timing == "none" else bus_timing)


def one(job: tuple) -> dict:
    from hybridiag.sim import simulate

    from hybridiag.campaign import evaluate
    from hybridiag.runtime import Diagnoser
    from hybridiag.systems import spec

    name, seed, bus_timing, systems = job
    cycle, duration = drive(name)
    c0 = time.process_time()
    df = simulate(cycle, seed=seed, noise=True, duration=duration, machine=spec(systems[0]).machine)
    c_sim = time.process_time() - c0
    out = {"drive": name, "seed": seed, "t_end": float(df["t"].iloc[-1]), "cpu_sim": c_sim, "systems": {}}
    soc = df["soc"].to_numpy()
    out["soc"] = (float(soc.min()), float(soc.max()))
    if bus_timing != "none":
        df = through_bus(df, seed, bus_timing)
    for s in systems:
        d = Diagnoser(s)
        v = d.run(df)
        if "t" not in v:
            v.insert(0, "t", df["t"].to_numpy())
        row = evaluate(v, s, "none", 0.0, d.signature)
        t = v["t"].to_numpy()
        first = {}
        for test in d.tests:
            a = np.flatnonzero(v[f"alarm_{s}_{test}"].to_numpy(dtype=bool))
            if a.size:
                first[test] = float(t[a[0]])
        out["systems"][s] = {
            "Tn_max": {test: float(np.nanmax(v[f"Tn_{s}_{test}"].to_numpy())) for test in d.tests},
            "alarms": int(row["false_alarms"]), "first_alarm": first,
            "dtc": not row["isolated"],  # isolated == no DTC confirmed, for a fault-free run
        }
        del v
    out["cpu"] = time.process_time() - c0
    with open("/proc/self/status") as f:
        hwm = [x for x in f if x.startswith("VmHWM")]
    out["hwm_gb"] = (int(hwm[0].split()[1]) / 2**20 if hwm
                     else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20)
    return out


def table(results: list[dict]) -> str:
    lines = ["| system | drive | seeds | max Tn per test | runs with an alarm (onsets) | runs with a DTC "
             "| CPU per drive [s] |", "|---|---|---|---|---|---|---|"]
    drives = list(dict.fromkeys(r["drive"] for r in results))
    for s in results[0]["systems"]:
        for name in drives:
            rs = [r for r in results if r["drive"] == name]
            seeds = sorted(r["seed"] for r in rs)
            tests = list(rs[0]["systems"][s]["Tn_max"])
            tn = ", ".join(f"T{t[1:]} {max(r['systems'][s]['Tn_max'][t] for r in rs):.2f}" for t in tests)
            alarmed = sum(r["systems"][s]["alarms"] > 0 for r in rs)
            onsets = sum(r["systems"][s]["alarms"] for r in rs)
            dtcs = sum(r["systems"][s]["dtc"] for r in rs)
            cpu = np.mean([r["cpu"] for r in rs])
            if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
                span = f"{seeds[0]}-{seeds[-1]}"
            else:
                span = ",".join(map(str, seeds))
            lines.append(f"| {s} | {name} ({rs[0]['t_end']:.0f} s) | {span} | {tn} | {alarmed} of {len(rs)} "
                         f"({onsets}) | {dtcs} of {len(rs)} | {cpu:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="60-69", help="seeds of the 4 x FTP75 drives")
    ap.add_argument("--soak-seeds", default="72,73", help="seeds of the 10 h longhaul drives")
    ap.add_argument("--highway-seeds", default="70,71", help="seeds of the 10 h repeated-highway drives")
    ap.add_argument("--wltc-seeds", default="74-79", help="seeds of the 4 x WLTC (held-out) drives")
    ap.add_argument("--bus-timing", choices=("real", "burst", "none"), default="real",
                    help="through the CAN bus with this timing first (default real), or none")
    ap.add_argument("--systems", default=",".join(SYSTEMS),
                    help="systems to diagnose, of one machine (ds1,ds2,ds3 on the DC machine; ds4)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    bt = a.bus_timing
    from hybridiag.systems import spec

    systems = tuple(a.systems.split(","))
    if len({spec(s).machine for s in systems}) != 1:
        raise SystemExit("--systems: every system of one run must have the same machine (ds4: map)")
    jobs = [("longhaul10h", s, bt, systems) for s in parse_seeds(a.soak_seeds)]
    jobs += [("highway10h", s, bt, systems) for s in parse_seeds(a.highway_seeds)]
    jobs += [("4xftp75", s, bt, systems) for s in parse_seeds(a.seeds)]
    jobs += [("4xwltc", s, bt, systems) for s in parse_seeds(a.wltc_seeds)]
    taken = (set(range(10)) | set(range(20, 30)) | set(range(40, 50)) | set(range(100, 200))
             | set(range(600, 616)) | set(range(1000, 1010)))
    used = {j[1] for j in jobs} & taken
    if used:
        raise SystemExit(f"seeds {sorted(used)} are evaluation, tuning or spent seeds: use fresh ones")
    t0 = time.time()
    results = []
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        for r in ex.map(one, jobs):
            results.append(r)
            bad = {s: x["first_alarm"] for s, x in r["systems"].items() if x["first_alarm"] or x["dtc"]}
            print(f"{r['drive']} seed {r['seed']}: {r['t_end']:.0f} s, CPU {r['cpu']:.1f} s "
                  f"(simulation {r['cpu_sim']:.1f} s), peak {r['hwm_gb']:.2f} GB, "
                  f"SoC {r['soc'][0]:.3f}-{r['soc'][1]:.3f}, first alarms {bad or 'none'}", flush=True)
    order = {"4xftp75": 0, "longhaul10h": 1, "highway10h": 2, "4xwltc": 3}
    results.sort(key=lambda r: (order[r["drive"]], r["seed"]))
    print()
    print(table(results))
    alarms = sum(x["alarms"] + x["dtc"] for r in results for x in r["systems"].values())
    hours = sum(r["t_end"] for r in results) / 3600
    print(f"\nbus timing {bt}: {len(results)} drives, {hours:.1f} h driven, "
          f"{time.time() - t0:.0f} s wall, {alarms} false alarms + DTCs")
    return 0 if alarms == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
