"""The ECU's timestamp quantisation equals float(f"{x:f}") for every double."""

from __future__ import annotations

import numpy as np
import pytest

from hybridiag.nodes.ecu import quantise_us, quantise_us_vector


def _fstring(t: np.ndarray) -> np.ndarray:
    return np.array([float(f"{x:f}") for x in t.tolist()], dtype=np.float64)


def _cases(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = 20_000
    ties = rng.integers(-10**12, 10**12, n) / 128.0       # x * 10**6 exactly k + 1/2
    halves = (rng.integers(0, 2**50, n) + 0.5) / 1e6       # fl(x * 1e6) a half-integer
    wall = np.round(rng.uniform(1.7e9, 1.8e9, n) * 1e9) / 1e9  # SocketCAN stamps (ns)
    dyadic = rng.integers(-2**40, 2**40, n) / 2.0 ** rng.integers(1, 45, n)
    bits = rng.integers(0, 2**64, n, dtype=np.uint64).view(np.float64)  # any double
    edge = np.array([0.0, -0.0, 5e-7, -5e-7, 1.5e-6, -1.5e-6, 2.5e-6, 1e-7, -1e-7, 4e-7,
                     -4e-7, 4.5e9, -4.5e9, 2**52 / 1e6, -(2**52) / 1e6,
                     np.nextafter(2**52 / 1e6, 0), 9e15, 1e300, -1e300, np.inf, -np.inf,
                     np.nan, 5e-324, -5e-324, 1.0000005, 1.0000025, 2.0**-20, -(2.0**-20)])
    parts = [ties, halves, -halves, wall, dyadic, bits, edge,
             rng.uniform(-1e4, 1e4, n), rng.uniform(0, 1e-5, n)]
    for a in (ties, halves):  # the doubles next to ties and half-integer products
        parts += [np.nextafter(a, np.inf), np.nextafter(a, -np.inf)]
    x = np.concatenate(parts)
    return x[rng.permutation(len(x))]


@pytest.mark.parametrize("seed", [0, 1])
def test_vector_equals_the_fstring_bit_for_bit(seed):
    x = _cases(seed)
    got, want = quantise_us_vector(x), _fstring(x)
    diff = got.view(np.uint64) != want.view(np.uint64)  # signed zeros and NaN too
    assert not diff.any(), (x[diff][:5], got[diff][:5], want[diff][:5])


def test_every_batch_size_and_the_fast_path_alone():
    x = _cases(2)
    fast = x[np.isfinite(x) & (np.abs(x) < 1e4)]
    fast = fast[np.abs(fast * 1e6 - np.rint(fast * 1e6)) != 0.5][:1000]  # no half-integer
    for a in (fast, x[:3], x[:15], x[:16], x[:17], x[:1000], x[:0]):
        got, want = quantise_us(a), _fstring(a)
        assert got.dtype == np.float64 and np.array_equal(got.view(np.uint64), want.view(np.uint64))
    t = np.linspace(1.0, 2.0, 100)  # a view of a frame array's field works as well
    assert np.array_equal(quantise_us(t[::2]), _fstring(t[::2]))
