"""Sensors (Table 4.2, (4.4)-(4.5)): true value + band-limited white noise + offset.

Band-limited white noise of power P sampled at Ts has variance P/Ts (THESIS_MAP). All
noise is drawn up front, one row per sensor in the order of hybridiag.signals.SENSORS,
from ``numpy.random.default_rng(seed)``: the same seed gives the same run bit for bit.
"""

from __future__ import annotations

import numpy as np

from hybridiag.signals import SENSORS

# the true signal each sensor measures
MEASURES = {
    "w_gb_sens": "w_gb", "w_e_sens": "w_e", "w_em_sens": "w_em", "w_w_sens": "w_w",
    "I_b_sens": "I_b", "I_em_sens": "I_em", "U_em_sens": "U_em", "T_em_sens": "T_em",
    "U_b_sens_a": "U_b", "U_b_sens_b": "U_b",
}


def noise_std(p: dict) -> dict[str, float]:
    """Standard deviation per sensor, sqrt(power / Ts)."""
    Ts = float(p["timing"]["Ts"])
    return {s: float(np.sqrt(float(p["sensors"]["noise_power"][s]) / Ts)) for s in SENSORS}


def draw_noise(n: int, seed: int, p: dict, enabled: bool = True) -> np.ndarray:
    """(len(SENSORS), n) array of noise samples; zeros when disabled."""
    if not enabled:
        return np.zeros((len(SENSORS), n))
    rng = np.random.default_rng(seed)
    std = noise_std(p)
    z = rng.standard_normal((len(SENSORS), n))
    z *= np.array([std[s] for s in SENSORS])[:, None]
    return z
