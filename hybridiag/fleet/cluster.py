"""Where a fleet run's tasks go: a Dask scheduler, or a LocalCluster on loopback.

``--scheduler tcp://HOST:PORT``, else ``DASK_SCHEDULER_ADDRESS`` (Dask's own
convention, also read from Dask's config as ``scheduler-address``), else a
``LocalCluster`` of worker processes (one thread each: the replay holds the GIL between
C calls) that listens on 127.0.0.1 only, the dashboard included.
"""

from __future__ import annotations

import logging
import os
from contextlib import contextmanager

from hybridiag.errors import InputError

LOOPBACK = "127.0.0.1"
NEEDS = "hybridiag fleet needs Dask: pip install 'hybridiag[fleet]'"


def scheduler_address(given: str | None) -> str | None:
    if given:
        return given
    env = os.environ.get("DASK_SCHEDULER_ADDRESS")
    if env:
        return env
    import dask

    return dask.config.get("scheduler-address", None) or None


def _check_address(addr: str) -> str:
    scheme, sep, rest = addr.partition("://")
    if not sep or not rest or ":" not in rest:
        raise InputError(f"scheduler address '{addr}': expected PROTOCOL://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return addr


@contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, dashboard: bool = True,
            timeout: float = 10.0):
    """Yield a ``distributed.Client``; a LocalCluster is made (and closed) when none is named."""
    try:
        import distributed
    except ImportError:
        raise InputError(NEEDS) from None
    addr = scheduler_address(scheduler)
    if addr:
        _check_address(addr)
        try:
            client = distributed.Client(addr, timeout=timeout)
        except (OSError, TimeoutError) as e:
            raise InputError(f"cannot reach the Dask scheduler at {addr}: {e}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise InputError(f"--workers must be >= 1, got {n}")
    cluster = distributed.LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, host=LOOPBACK, protocol="tcp",
        dashboard_address=f"{LOOPBACK}:0" if dashboard else None, silence_logs=logging.ERROR,
    )
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
