"""Fleet replay: many logs of many vehicles through the diagnosis on a Dask cluster.

``hybridiag fleet LOGS --system ... --out DIR`` (:mod:`.cli`) sends one task per log
(:func:`.task.replay_log`) to the workers, which write the verdicts as a Parquet
dataset partitioned by vehicle and day (:mod:`.store`), and returns a small record per
log from which the client builds the fleet summary (:mod:`.summary`). Dask is an
optional dependency (``pip install 'hybridiag[fleet]'``): only :mod:`.cluster` and
:mod:`.run` import it, when a run starts.
"""

from .logs import LogEntry, discover
from .store import read_results

__all__ = ["LogEntry", "discover", "read_results"]
