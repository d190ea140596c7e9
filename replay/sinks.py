"""Where verdicts go, chunk by chunk: .parquet, .csv or a results .mcap.

The results MCAP has one JSON channel per system, ``/diag/<sys>`` (``t``, then
``r_/T_/Tn_/valid_/alarm_<sys>_<test>``, ``diag_<sys>``, ``dtc_<sys>``), and the
sampled inputs on ``/signals`` (``t`` and hybridiag.signals.DIAG_INPUTS), each message
stamped with the sample's log time, so that Foxglove plots them as they are.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa

from hybridiag.formats.registry import RESULT_SUFFIXES, check_output


def check_out(path: str) -> str:
    return check_output(path, RESULT_SUFFIXES, "--out")


class Sink:
    def __init__(self, path: str, systems, real: type = np.float32) -> None:
        self.path = path
        self.real = real
        self.systems = tuple(systems)
        self.suffix = check_out(path)
        self._pq = None
        self._csv = None
        self._mcap = None
        self._ch: dict[str, int] = {}
        self._schema = None

    def write(self, inputs: pd.DataFrame, verdicts: pd.DataFrame, t0_log: float) -> None:
        if self.suffix == ".parquet":
            import pyarrow.parquet as pq

            table = self._arrow(verdicts)
            if self._pq is None:
                self._schema = table.schema
                # dictionary-encode only the fault-name strings: trying it on every float
                # column costs more than all the rest of the write; min/max statistics
                # only for t (what a reader filters on)
                strings = [f.name for f in self._schema if not (
                    pa.types.is_floating(f.type) or pa.types.is_boolean(f.type))]
                self._pq = pq.ParquetWriter(
                    self.path, self._schema, compression="snappy", use_dictionary=strings,
                    write_statistics=["t"],
                )
            self._pq.write_table(table.cast(self._schema))
        elif self.suffix == ".csv":
            # pyarrow's C++ CSV writer: pandas' to_csv takes ~10x longer on long logs
            import pyarrow.csv as pacsv

            table = pa.Table.from_pandas(verdicts, preserve_index=False)
            if self._csv is None:
                self._schema = table.schema
                self._csv = pacsv.CSVWriter(self.path, self._schema)
            self._csv.write_table(table.cast(self._schema))
        else:
            from hybridiag.formats.results_mcap import McapOut

            if self._mcap is None:
                self._mcap = McapOut(self.path)
            for s in self.systems:
                cols = ["t"] + [c for c in verdicts.columns if c.endswith(f"_{s}") or f"_{s}_" in c]
                part = verdicts[cols]
                if s not in self._ch:
                    self._ch[s] = self._mcap.channel(f"/diag/{s}", part, title=f"hybridiag/Verdicts_{s}")
                self._mcap.rows(self._ch[s], part, t0=t0_log)
            if "/signals" not in self._ch:
                self._ch["/signals"] = self._mcap.channel("/signals", inputs, title="hybridiag/Signals")
            self._mcap.rows(self._ch["/signals"], inputs, t0=t0_log)

    def _arrow(self, verdicts: pd.DataFrame):
        """The verdicts as an Arrow table, column by column (no pandas conversion threads).

        r/T/Tn are stored as float32: the C core computes them in float (hd_real), so
        float32 holds them exactly and the file is a third smaller and twice as fast to
        write. A double-precision core's verdicts would keep float64 (``real``).
        """
        cols = {}
        for c in verdicts.columns:
            x = verdicts[c]
            if c != "t" and x.dtype == np.float64 and c.startswith(("r_", "T_", "Tn_")):
                cols[c] = pa.array(x.to_numpy(dtype=self.real))
            else:
                cols[c] = pa.array(x.to_numpy() if x.dtype != object and x.dtype.kind in "fbiu" else x)
        return pa.table(cols)

    def close(self) -> None:
        if self._pq is not None:
            self._pq.close()
        if self._csv is not None:
            self._csv.close()
        if self._mcap is not None:
            self._mcap.close()
        self._pq = self._csv = self._mcap = None
