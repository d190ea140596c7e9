"""A fleet run on a Dask client: skip what is done, one task per log, collect the markers.

Failure handling is Dask's: a worker that dies takes its running task with it, and the
scheduler runs the task again on another worker (up to
``distributed.scheduler.allowed-failures`` times, then the future fails with
``KilledWorker``: that log is reported failed). A log the replay rejects comes back as
an error record. Either way it costs that log only.
"""

from __future__ import annotations

import hashlib
import os
import sys
from dataclasses import dataclass, field

from .logs import LogEntry
from .store import Store
from .task import FleetOptions, error_record, is_current, replay_log


@dataclass
class FleetResult:
    records: list[dict]                 # one per log, in the order given: marker or error
    replayed: int = 0                   # logs replayed in this run
    skipped: int = 0                    # logs already done (marker current)
    interrupted: int = 0                # task attempts that died with their worker
    failed: list[dict] = field(default_factory=list)


def task_key(out: str, entry: LogEntry, opt: FleetOptions) -> str:
    """Dask key of a log's task: one per (output, log, systems), so a duplicate is run once."""
    h = hashlib.sha1(f"{os.path.realpath(out)}\0{','.join(opt.systems)}".encode()).hexdigest()[:8]
    return f"hybridiag-fleet-{h}-{entry.key}"


def run_fleet(entries: list[LogEntry], out: str, opt: FleetOptions, client, *,
              redo: bool = False, progress: bool = False) -> FleetResult:
    from distributed import as_completed

    store = Store(out)
    store.open(opt.systems)
    store.sweep_tmp()  # an earlier run's leftovers
    records: dict[str, dict] = {}
    todo = []
    for e in entries:
        rec = store.load_marker(e.key)
        if not redo and is_current(rec, e, opt):
            records[e.key] = rec
        else:
            todo.append(e)
    result = FleetResult([], skipped=len(entries) - len(todo))
    out_abs = os.path.abspath(out)
    by_key = {}
    futures = []
    for e in todo:
        f = client.submit(replay_log, e, out_abs, opt, key=task_key(out_abs, e, opt), pure=False)
        by_key[f.key] = e
        futures.append(f)
    bar = None
    if progress and futures:
        from tqdm import tqdm

        bar = tqdm(total=len(futures), unit=" log", file=sys.stderr)
    for f in as_completed(futures):
        e = by_key[f.key]
        try:
            rec = f.result()
        except Exception as ex:  # noqa: BLE001 - KilledWorker and whatever the engine raises
            rec = error_record(e, f"{e.path}: {_engine_error(ex)}")
        records[e.key] = rec
        f.release()
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    result.interrupted = store.sweep_tmp()
    result.replayed = len(todo)
    result.records = [records[e.key] for e in entries]
    result.failed = [r for r in result.records if r.get("error")]
    return result


def _engine_error(ex: BaseException) -> str:
    name = type(ex).__name__
    if name == "KilledWorker":
        return "every worker that ran it died (KilledWorker); not replayed"
    return f"the task failed on the cluster: {name}: {ex}"
