"""Where verdicts go, chunk by chunk: .parquet, .csv or a results .mcap.

The writer is hybridiag.formats.results.ResultsWriter, shared with ``ecu`` and ``hil``
so that a column has one dtype and a topic one name whichever command wrote it.
"""

from __future__ import annotations

from hybridiag.formats.results import ResultsWriter as Sink
from hybridiag.formats.results import check_out

__all__ = ["Sink", "check_out"]
