"""Latency quantiles of a node that runs for hours, in bounded memory.

:class:`LatencyHistogram` counts each latency (seconds) in a log-linear bucket of whole
microseconds: below 2 048 us one bucket per microsecond, above it 1 024 buckets per
power of two (a bucket's width is under 0.1 % of its values). Quantiles are nearest-rank
(the smallest value with at least q of the counts at or below it), reported as the
bucket's lower edge: to the microsecond below 2.048 ms, within 0.1 % above (a latency
over 2**32 us, 71 min, counts in the last bucket). Count, mean and max are exact. The
memory is one array of 23 552 counts (184 kB), the same however long the node runs.
"""

from __future__ import annotations

import math

import numpy as np

_EXACT_BITS = 11  # below 2**11 us: one bucket per us
_SUB_BITS = 10    # above: 2**10 buckets per power of two
_MAX_US = (1 << 32) - 1


def _bucket(us: int) -> int:
    """The bucket of a latency in whole microseconds; its lower edge is :func:`_edge`."""
    if us < (1 << _EXACT_BITS):
        return us
    shift = us.bit_length() - _SUB_BITS - 1  # >= 1: us >> shift has _SUB_BITS + 1 bits
    return (1 << _EXACT_BITS) + ((shift - 1) << _SUB_BITS) + (us >> shift) - (1 << _SUB_BITS)


def _edge(b: int) -> int:
    if b < (1 << _EXACT_BITS):
        return b
    b -= 1 << _EXACT_BITS
    shift = (b >> _SUB_BITS) + 1
    return ((b & ((1 << _SUB_BITS) - 1)) + (1 << _SUB_BITS)) << shift


class LatencyHistogram:
    def __init__(self) -> None:
        self.counts = np.zeros(_bucket(_MAX_US) + 1, dtype=np.int64)
        self.n = 0
        self.total = 0.0
        self.max = -math.inf

    def add(self, seconds: float) -> None:
        us = min(max(0, int(seconds * 1e6)), _MAX_US) if seconds == seconds else _MAX_US
        self.counts[_bucket(us)] += 1
        self.n += 1
        self.total += seconds
        if seconds > self.max:
            self.max = seconds

    def quantile(self, q: float) -> float:
        """Nearest-rank q quantile, seconds (NaN when empty)."""
        if not self.n:
            return math.nan
        rank = max(1, math.ceil(q * self.n))
        b = int(np.searchsorted(np.cumsum(self.counts), rank))
        return _edge(b) * 1e-6

    @property
    def mean(self) -> float:
        return self.total / self.n if self.n else math.nan
