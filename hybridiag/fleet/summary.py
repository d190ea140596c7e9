"""The fleet summary, built on the client from the logs' markers (never from the dataset).

- :func:`log_table`: one row per log (done or failed): frames, hours, lost frames, per
  system the final DTC, the first alarm and the invalid fraction;
- :func:`dtc_table`: every DTC event (a fault confirmed, or cleared by a restart) of
  every log, one row each, the table a service engineer filters by vehicle or fault;
- :func:`vehicle_table`: per vehicle the faults found, first alarm, first DTC, DTC
  count, invalid fractions, lost frames;
- :func:`timeline`: a figure with a lane per vehicle: its logs and its DTC events.

Times: ``t`` is seconds from the log's first sample (as in ``hybridiag replay``);
``time`` is UTC where the log's time base is known (absolute timestamps, or the
manifest's ``start``), else empty.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

TS_S = 0.0125  # the core's sample period: samples -> hours


def _utc(t0: float | None, t: float | None):
    if t0 is None or t is None:
        return pd.NaT
    return pd.Timestamp(int(round((t0 + t) * 1e6)), unit="us", tz="UTC")


def _order(rec: dict) -> tuple:
    t0 = rec.get("t0")
    return (rec["vehicle"], 0 if t0 is not None else 1, t0 or 0.0, rec["log"])


def _invalid_fraction(d: dict) -> float:
    n = d["samples"] * max(len(d["tests"]), 1)
    return sum(d["invalid"].values()) / n if n else math.nan


def _first_alarm(rec: dict) -> tuple[float, str] | None:
    best = None
    for s, d in rec.get("diag", {}).items():
        for test, t in d["first_alarm"].items():
            if best is None or t < best[0]:
                best = (t, f"{s}/{test}")
    return best


def log_table(records: list[dict], systems) -> pd.DataFrame:
    rows = []
    for rec in sorted(records, key=_order):
        row = {"vehicle": rec["vehicle"], "log": rec["log"],
               "status": "failed" if rec.get("error") else "ok", "error": rec.get("error", "")}
        if not rec.get("error"):
            row.update({
                "format": rec["format"], "frames": rec["frames"], "samples": rec["samples"],
                "hours": rec["samples"] * TS_S / 3600.0, "start": _utc(rec["t0"], 0.0),
                "lost_frames": rec["lost"], "unknown_ids": rec["unknown_ids"],
                "skipped": rec["skipped"], "stopped_early": rec["stopped_early"],
                "time_jumps": len(rec["time_jumps"]),
            })
            for s in systems:
                d = rec["diag"][s]
                first = min(d["first_alarm"].values(), default=math.nan)
                row[f"dtc_{s}"] = d["final_dtc"]
                row[f"first_alarm_{s}"] = first
                row[f"invalid_{s}"] = _invalid_fraction(d)
        rows.append(row)
    return pd.DataFrame(rows)


DTC_COLUMNS = ["vehicle", "log", "system", "fault", "event", "t", "time", "day"]


def dtc_table(records: list[dict]) -> pd.DataFrame:
    rows = []
    for rec in sorted(records, key=_order):
        if rec.get("error"):
            continue
        for s, fault, event, t in rec["dtc_events"]:
            at = _utc(rec["t0"], t)
            rows.append({"vehicle": rec["vehicle"], "log": rec["log"], "system": s,
                         "fault": fault, "event": event, "t": t, "time": at,
                         "day": "unknown" if at is pd.NaT else at.strftime("%Y-%m-%d")})
    df = pd.DataFrame(rows, columns=DTC_COLUMNS)
    df["time"] = pd.to_datetime(df["time"], utc=True).astype("datetime64[us, UTC]")
    return df


def vehicle_table(records: list[dict], systems) -> pd.DataFrame:
    by: dict[str, list[dict]] = {}
    for rec in sorted(records, key=_order):
        by.setdefault(rec["vehicle"], []).append(rec)
    rows = []
    for vehicle, recs in by.items():
        ok = [r for r in recs if not r.get("error")]
        row = {
            "vehicle": vehicle, "logs": len(recs), "failed": len(recs) - len(ok),
            "frames": sum(r["frames"] for r in ok),
            "hours": sum(r["samples"] for r in ok) * TS_S / 3600.0,
            "lost_frames": sum(r["lost"] for r in ok),
            "unknown_ids": sum(r["unknown_ids"] for r in ok),
        }
        faults = sorted({f for r in ok for s, f, e, _ in r["dtc_events"] if e == "confirmed"})
        row["faults"] = ", ".join(faults)
        row["dtc_events"] = sum(1 for r in ok for ev in r["dtc_events"] if ev[2] == "confirmed")
        row.update({"first_alarm": pd.NaT, "first_alarm_log": "", "first_alarm_t": math.nan,
                    "first_alarm_test": "", "first_dtc": pd.NaT, "first_dtc_log": "",
                    "first_dtc_t": math.nan, "first_dtc_fault": ""})
        for r in ok:  # in time order: the first log with an alarm has the first alarm
            fa = _first_alarm(r)
            if fa is not None:
                row.update(first_alarm=_utc(r["t0"], fa[0]), first_alarm_log=r["log"],
                           first_alarm_t=fa[0], first_alarm_test=fa[1])
                break
        for r in ok:
            conf = [ev for ev in r["dtc_events"] if ev[2] == "confirmed"]
            if conf:
                s, f, _, t = min(conf, key=lambda ev: ev[3])
                row.update(first_dtc=_utc(r["t0"], t), first_dtc_log=r["log"], first_dtc_t=t,
                           first_dtc_fault=f"{s}/{f}")
                break
        for s in systems:
            n = sum(r["diag"][s]["samples"] * max(len(r["diag"][s]["tests"]), 1) for r in ok)
            inv = sum(sum(r["diag"][s]["invalid"].values()) for r in ok)
            row[f"invalid_{s}"] = inv / n if n else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def timeline(records: list[dict], out: str | Path) -> Path:
    """A lane per vehicle: its logs as bars, DTC confirmations as markers (one per fault)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in sorted(records, key=_order) if not r.get("error")]
    vehicles = sorted({r["vehicle"] for r in records})
    # UTC when any log has a time base; logs without one are then counted, not drawn
    absolute = any(r["t0"] is not None for r in ok)
    untimed = {v: 0 for v in vehicles}
    if absolute:
        for r in ok:
            untimed[r["vehicle"]] += r["t0"] is None
        ok = [r for r in ok if r["t0"] is not None]
    faults = sorted({ev[1] for r in ok for ev in r["dtc_events"]})
    color = {f: f"C{i % 10}" for i, f in enumerate(faults)}
    fig, ax = plt.subplots(figsize=(10, 0.5 * len(vehicles) + 1.6))
    cursor = {v: 0.0 for v in vehicles}  # relative time base: s recorded so far
    seen = set()
    lo, hi = float("inf"), float("-inf")
    for r in ok:
        y = vehicles.index(r["vehicle"])
        dur = r["samples"] * TS_S
        if absolute:  # matplotlib dates: days since 1970-01-01
            x0, unit = r["t0"] / 86400.0, 86400.0
        else:
            x0, unit = cursor[r["vehicle"]], 1.0
            cursor[r["vehicle"]] += dur + 60.0
        ax.barh(y, dur / unit, left=x0, height=0.5, color="0.8", edgecolor="0.55", lw=0.5)
        lo, hi = min(lo, x0), max(hi, x0 + dur / unit)
        for _s, f, event, t in r["dtc_events"]:
            if event != "confirmed":
                continue
            ax.plot([x0 + t / unit], [y], marker="v", ms=8, color=color[f], ls="none",
                    label=f if f not in seen else None)
            seen.add(f)
    failed = {v: sum(1 for r in records if r["vehicle"] == v and r.get("error")) for v in vehicles}
    def label(v):
        notes = [f"{failed[v]} failed"] * bool(failed[v]) + [f"{untimed[v]} without time"] * bool(untimed[v])
        return v + (f"  ({', '.join(notes)})" if notes else "")

    ax.set_yticks(range(len(vehicles)), [label(v) for v in vehicles])
    ax.invert_yaxis()
    if hi > lo:
        pad = 0.03 * (hi - lo)
        ax.set_xlim(lo - pad, hi + pad)
    if absolute:
        import matplotlib.dates as mdates

        ax.xaxis_date(tz="UTC")
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(ax.xaxis.get_major_locator()))
        ax.set_xlabel("time (UTC)")
    else:
        ax.set_xlabel("s of recording per vehicle (logs in order, time base unknown)")
    if seen:
        ax.legend(title="DTC confirmed", fontsize=8, title_fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0))
    ax.set_title(f"Fleet timeline: {len(ok)} logs of {len(vehicles)} vehicles (grey: logs)",
                 fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_all(records: list[dict], systems, out_dir: str | Path) -> dict[str, Path]:
    """The tables (CSV; the DTC events also as Parquet) and the figure under ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    vt = vehicle_table(records, systems)
    paths["vehicles"] = out_dir / "vehicles.csv"
    vt.to_csv(paths["vehicles"], index=False)
    paths["logs"] = out_dir / "logs.csv"
    log_table(records, systems).to_csv(paths["logs"], index=False)
    dt = dtc_table(records)
    paths["dtc_events"] = out_dir / "dtc_events.csv"
    dt.to_csv(paths["dtc_events"], index=False)
    dt.to_parquet(out_dir / "dtc_events.parquet", index=False)
    paths["timeline"] = timeline(records, out_dir / "timeline.png")
    return paths
