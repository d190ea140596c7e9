"""The replay command's fixed costs: no pandas, cantools or python-can on the way from a
log to a parquet/CSV results file (their imports were ~0.6 s of a 1 s replay), a DBC
parsed once and its checked layouts cached by content, and the same files as before."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from hybridiag.replay import replay

from hybridiag.can import codec as cd
from hybridiag.formats.writers import write_frames

HEAVY = ("pandas", "cantools", "can", "asammdf", "sympy")

PROBE = r"""
import sys
from hybridiag.cli import main
rc = main(["replay", *sys.argv[1:]])
print("LOADED", " ".join(sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))))
sys.exit(rc)
""".replace("HEAVY", repr(HEAVY))


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from hybridiag.sim import simulate

    df = simulate("ftp75", faults=["f_em_R=-0.5@20"], seed=6, noise=True, duration=40)
    d = tmp_path_factory.mktemp("fast")
    frames = cd.Codec.default().encode(df)
    for s in ("mcap", "log"):
        write_frames(frames, d / f"d.{s}")
    return d


def _probe(args, cache) -> tuple[int, set[str], str]:
    env = dict(os.environ, HYBRIDIAG_CACHE=str(cache))
    r = subprocess.run([sys.executable, "-c", PROBE, *map(str, args)], capture_output=True,
                       text=True, env=env, timeout=300)
    line = [x for x in r.stdout.splitlines() if x.startswith("LOADED")][-1]
    return r.returncode, set(line.split()[1:]), r.stderr


@pytest.mark.parametrize("fmt,out", [("mcap", "parquet"), ("log", "csv")])
def test_replay_to_a_results_file_imports_no_table_library(drive, tmp_path, fmt, out):
    cache = tmp_path / "cache"
    rc, first, err = _probe([drive / f"d.{fmt}", "--system", "all", "-q", "--out",
                             tmp_path / f"r1.{out}"], cache)
    assert rc == 0, err
    assert "cantools" in first  # a DBC never seen: parsed and checked by cantools, cached
    rc, loaded, err = _probe([drive / f"d.{fmt}", "--system", "all", "-q", "--out",
                              tmp_path / f"r2.{out}"], cache)
    assert rc == 0, err
    assert loaded == set(), f"imported {loaded}"
    # the same verdicts as the table API (which builds them with pandas)
    want = replay(drive / f"d.{fmt}", "all")
    got = pd.read_parquet(tmp_path / "r2.parquet") if out == "parquet" else \
        pd.read_csv(tmp_path / "r2.csv")
    assert list(got.columns) == list(want.columns)
    for c in want.columns:
        a, b = got[c].to_numpy(), want[c].to_numpy()
        if c.startswith(("diag_", "dtc_")):
            assert [str(x) if x == x else "" for x in a] == list(b), c
        elif b.dtype.kind == "f":
            a = pd.to_numeric(got[c]).to_numpy(dtype=np.float64)
            if out == "parquet":
                b = b.astype(got[c].dtype)
            assert np.array_equal(a, b, equal_nan=True), c
        else:
            assert np.array_equal(a.astype(b.dtype), b), c


def test_dbc_layouts_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDIAG_CACHE", str(tmp_path / "cache"))
    ref = cd.Codec()
    files = list((tmp_path / "cache" / "dbc").glob("*.json"))
    assert len(files) == 1
    assert cd.Codec().messages == ref.messages  # read back from the cache
    # a damaged cache entry is parsed again (never trusted half-written)
    for bad in ('[{"name": ', '[1]', '[{"name": "x"}]', '{}'):
        files[0].write_text(bad)
        assert cd.Codec().messages == ref.messages, bad
    assert json.loads(files[0].read_text())  # and written whole again
    # another DBC (one scale changed) is another entry, with its own layouts
    text = cd.dbc_path().read_text(encoding="cp1252")
    other = tmp_path / "other.dbc"
    line = next(x for x in text.splitlines() if x.strip().startswith("SG_ w_gb_sens"))
    other.write_text(text.replace(line, line.replace("(0.003,", "(0.006,")), encoding="cp1252")
    c = cd.Codec(other)
    assert c.by_name[ref.signal_message["w_gb_sens"].name].signal("w_gb_sens").scale != \
        ref.by_name[ref.signal_message["w_gb_sens"].name].signal("w_gb_sens").scale
    assert len(list((tmp_path / "cache" / "dbc").glob("*.json"))) == 2
    assert c.db.get_message_by_name(ref.messages[0].name)  # cantools on demand
