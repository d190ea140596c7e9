"""The output directory of a fleet run: a Parquet dataset plus markers, exactly once.

Layout under ``DIR``::

    vehicle=<id>/day=<YYYY-MM-DD|unknown>/<log stem>-<key>.parquet   the verdicts (hive)
    _done/<key>.json       one per finished log: what it found (the fleet summary's input)
    _tmp/                  files being written (ignored by Parquet readers: leading '_')
    _summary/              the fleet tables and the figure
    _fleet.json            the systems this dataset holds (a rerun must ask for the same)

Exactly once: a worker writes its files under ``_tmp/`` with a name of its own, renames
them to their final, deterministic names when the log is complete (``os.replace`` is
atomic on one file system), and writes the marker last. A log is done iff its marker
exists; an attempt that died left only files in ``_tmp/`` (swept and counted) or files
that its retry replaces under the same names. Only one fleet run may write to a
directory at a time.
"""

from __future__ import annotations

import glob
import json
import os
import re
import uuid

from hybridiag.errors import InputError

MARKER_VERSION = 1
_STEM_BAD = re.compile(r"[^A-Za-z0-9_.-]+")


class Store:
    def __init__(self, root: str | os.PathLike) -> None:
        self.root = os.fspath(root)
        self.tmp_dir = os.path.join(self.root, "_tmp")
        self.done_dir = os.path.join(self.root, "_done")
        self.summary_dir = os.path.join(self.root, "_summary")

    # -- layout -------------------------------------------------------------------
    def part_path(self, vehicle: str, day: str, log: str, key: str) -> str:
        name = os.path.basename(log)
        for _ in range(2):  # drive.log.gz -> drive
            name = os.path.splitext(name)[0] if "." in name else name
        stem = _STEM_BAD.sub("_", name)[:40] or "log"
        return os.path.join(self.root, f"vehicle={vehicle}", f"day={day}", f"{stem}-{key}.parquet")

    def marker_path(self, key: str) -> str:
        return os.path.join(self.done_dir, f"{key}.json")

    def tmp_path(self, key: str, attempt: str, what: str) -> str:
        """A name no other attempt uses (``attempt`` from :func:`new_attempt`)."""
        return os.path.join(self.tmp_dir, f"{key}.{attempt}.{what}")

    # -- setup --------------------------------------------------------------------
    def open(self, systems: tuple[str, ...]) -> None:
        """Create the directory, or check that it holds a dataset of the same systems."""
        if os.path.exists(self.root) and not os.path.isdir(self.root):
            raise InputError(f"--out {self.root}: exists and is not a directory")
        meta = os.path.join(self.root, "_fleet.json")
        if os.path.isfile(meta):
            with open(meta, encoding="utf-8") as f:
                old = tuple(json.load(f).get("systems", ()))
            if old != tuple(systems):
                raise InputError(
                    f"--out {self.root}: holds results of --system {','.join(old)}; "
                    f"use another directory for {','.join(systems)}"
                )
        elif os.path.isdir(self.root) and any(
            not n.startswith(".") for n in os.listdir(self.root)
        ):
            raise InputError(f"--out {self.root}: not empty and not a fleet dataset")
        for d in (self.root, self.tmp_dir, self.done_dir):
            os.makedirs(d, exist_ok=True)
        if not os.path.isfile(meta):
            self._write_json(meta, {"systems": list(systems), "version": MARKER_VERSION})

    def sweep_tmp(self) -> int:
        """Remove what attempts left in ``_tmp/``; how many attempts that was.

        Call only while no task of this directory runs (before and after a run).
        """
        if not os.path.isdir(self.tmp_dir):
            return 0
        attempts = set()
        for name in os.listdir(self.tmp_dir):
            attempts.add(".".join(name.split(".")[:2]))  # key.attempt
            _remove(os.path.join(self.tmp_dir, name))
        for name in os.listdir(self.done_dir) if os.path.isdir(self.done_dir) else ():
            if name.endswith(".part"):  # a marker being written when its writer died
                _remove(os.path.join(self.done_dir, name))
        return len(attempts)

    # -- markers ------------------------------------------------------------------
    def load_marker(self, key: str) -> dict | None:
        try:
            with open(self.marker_path(key), encoding="utf-8") as f:
                rec = json.load(f)
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return None  # unreadable: the log is redone
        return rec if rec.get("version") == MARKER_VERSION else None

    def write_marker(self, rec: dict) -> None:
        self._write_json(self.marker_path(rec["key"]), rec)

    def _write_json(self, path: str, obj: dict) -> None:
        tmp = path + f".{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(obj, f, indent=1, allow_nan=False)
        os.replace(tmp, path)

    def retire(self, key: str, keep: set[str] = frozenset()) -> None:
        """Remove a log's marker, then its result files (except ``keep``).

        The marker goes first: without it the log counts as not done, whatever
        files a crash in between leaves (its next run replaces or removes them).
        """
        old = self.load_marker(key)
        _remove(self.marker_path(key))
        files = {os.path.join(self.root, p) for p in (old or {}).get("files", [])}
        pattern = os.path.join(glob.escape(self.root), "vehicle=*", "day=*", f"*-{key}.parquet")
        files |= set(glob.glob(pattern))
        for p in files - keep:
            _remove(p)


def new_attempt() -> str:
    """The writing process and a random part: one per task attempt."""
    return f"{os.getpid()}-{uuid.uuid4().hex[:8]}"


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


def read_results(root: str | os.PathLike, **filters):
    """The dataset as one DataFrame, vehicle and day read as strings from the folders.

    ``filters`` are equalities (``vehicle='V01'``, ``log='...'``) pushed down to the
    scan. (``pandas.read_parquet(root)`` works too, but infers a vehicle id of digits
    as an integer.)
    """
    import pyarrow as pa
    import pyarrow.dataset as ds

    part = ds.partitioning(pa.schema([("vehicle", pa.string()), ("day", pa.string())]), flavor="hive")
    data = ds.dataset(os.fspath(root), format="parquet", partitioning=part)
    expr = None
    for k, v in filters.items():
        e = ds.field(k) == v
        expr = e if expr is None else expr & e
    return data.to_table(filter=expr).to_pandas()
