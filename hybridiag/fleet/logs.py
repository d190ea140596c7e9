"""Which logs a fleet run replays, and for which vehicle: a directory, a glob, or a manifest.

- A directory is searched recursively for logs (every suffix the replay reads, ``.gz``
  looked through); the vehicle is the first folder below it (``LOGS/<vehicle>/...``),
  and for logs lying directly in it, the directory's own name.
- A glob (``'logs/**/*.blf'``, quoted so that the shell leaves it) or a log file: the
  vehicle is the name of the folder the log is in.
- A manifest is a CSV file whose header names the columns ``path`` and ``vehicle``, and
  optionally ``dbc`` (the CAN matrix of that log) and ``start`` (ISO 8601 time of the
  log's first frame, for logs whose times are relative, e.g. Vector ASC). Relative paths
  are taken from the manifest's folder. A python-can CSV log is told apart by its header.

Each log gets a key (a hash of its real path) that names its results and its marker in
the output, so that a rerun finds what is already done.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import os
import re
from dataclasses import dataclass
from datetime import datetime, timezone

from hybridiag.errors import InputError

VEHICLE_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
MANIFEST_COLUMNS = ("path", "vehicle", "dbc", "start")


@dataclass(frozen=True)
class LogEntry:
    path: str                 # as the user gave it (what the results' ``log`` column says)
    vehicle: str
    dbc: str | None = None
    start: float | None = None  # epoch s of the log's first frame, for relative-time logs

    @property
    def key(self) -> str:
        return log_key(self.path)

    def stat(self) -> tuple[int, int]:
        st = os.stat(self.path)
        return st.st_size, st.st_mtime_ns


def log_key(path: str) -> str:
    """16 hex digits naming a log's results: the same file gives the same key on rerun."""
    return hashlib.sha1(os.path.realpath(path).encode("utf-8", "surrogateescape")).hexdigest()[:16]


def log_suffixes() -> tuple[str, ...]:
    from hybridiag.formats.registry import LOG_FORMATS

    return tuple(LOG_FORMATS)


def is_log(path: str) -> bool:
    name = path.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    return name.endswith(log_suffixes())


def check_vehicle(vehicle: str, where: str) -> str:
    if not VEHICLE_RE.match(vehicle):
        raise InputError(
            f"{where}: vehicle id '{vehicle}' is not usable as a folder name "
            "(letters, digits, '_', '.', '-'; at most 64)"
        )
    return vehicle


def parse_start(text: str, where: str) -> float:
    """ISO 8601 -> epoch s; a time without a zone is UTC."""
    try:
        dt = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise InputError(f"{where}: start '{text}' is not an ISO 8601 time") from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return dt.timestamp()


def is_manifest(path: str) -> bool:
    if not path.lower().endswith(".csv") or not os.path.isfile(path):
        return False
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        head = next(csv.reader([f.readline()]), [])
    names = [h.strip().lower() for h in head]
    return "path" in names and "vehicle" in names


def read_manifest(path: str) -> list[LogEntry]:
    base = os.path.dirname(os.path.abspath(path))
    out = []
    with open(path, encoding="utf-8", newline="") as f:
        rows = csv.DictReader(f)
        fields = [h.strip().lower() for h in rows.fieldnames or []]
        unknown = [h for h in fields if h not in MANIFEST_COLUMNS]
        if unknown:
            raise InputError(f"{path}: unknown manifest column(s) {', '.join(unknown)} "
                             f"(columns: {', '.join(MANIFEST_COLUMNS)})")
        for n, raw in enumerate(rows, start=2):
            row = {(k or "").strip().lower(): (v or "").strip() for k, v in raw.items()}
            where = f"{path} line {n}"
            if not row.get("path"):
                if not any(row.values()):
                    continue  # blank line
                raise InputError(f"{where}: no path")
            log = row["path"] if os.path.isabs(row["path"]) else os.path.join(base, row["path"])
            vehicle = check_vehicle(row.get("vehicle", ""), where)
            dbc = row.get("dbc") or None
            if dbc and not os.path.isabs(dbc):
                dbc = os.path.join(base, dbc)
            start = parse_start(row["start"], where) if row.get("start") else None
            out.append(LogEntry(os.path.normpath(log), vehicle, dbc, start))
    return out


def _from_directory(d: str) -> list[LogEntry]:
    d = os.path.normpath(d)
    own = os.path.basename(os.path.abspath(d))
    out = []
    for root, dirs, files in os.walk(d):
        dirs[:] = sorted(x for x in dirs if not x.startswith((".", "_")))
        for name in sorted(files):
            p = os.path.join(root, name)
            if name.startswith(".") or not is_log(name) or is_manifest(p):
                continue
            rel = os.path.relpath(root, d)
            vehicle = own if rel == "." else rel.split(os.sep)[0]
            out.append(LogEntry(p, check_vehicle(vehicle, p)))
    return out


def _from_file(p: str) -> LogEntry:
    vehicle = os.path.basename(os.path.dirname(os.path.abspath(p)))
    return LogEntry(os.path.normpath(p), check_vehicle(vehicle, p))


def discover(specs: list[str]) -> list[LogEntry]:
    """The logs named by ``specs`` (directories, globs, manifests, log files), each once."""
    entries: list[LogEntry] = []
    for spec in specs:
        if os.path.isdir(spec):
            found = _from_directory(spec)
            if not found:
                raise InputError(f"{spec}: no logs in this directory (suffixes {', '.join(log_suffixes())})")
            entries += found
        elif is_manifest(spec):
            found = read_manifest(spec)
            if not found:
                raise InputError(f"{spec}: the manifest lists no logs")
            entries += found
        elif os.path.isfile(spec):
            entries.append(_from_file(spec))
        elif glob.has_magic(spec):
            found = [p for p in sorted(glob.glob(spec, recursive=True)) if os.path.isfile(p)]
            if not found:
                raise InputError(f"{spec}: the pattern matches no file")
            entries += [_from_file(p) for p in found]
        else:
            raise InputError(f"{spec}: no such file or directory")
    seen: dict[str, LogEntry] = {}
    for e in entries:
        if not os.path.isfile(e.path):
            raise InputError(f"{e.path}: no such file")
        old = seen.get(e.key)
        if old is not None and old.vehicle != e.vehicle:
            raise InputError(f"{e.path}: listed for two vehicles ({old.vehicle}, {e.vehicle})")
        seen.setdefault(e.key, e)
    return list(seen.values())
