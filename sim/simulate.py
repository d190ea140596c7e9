"""``simulate``: cycle + faults + seed -> an 80 Hz DataFrame (docs/sim.md)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from hybridiag.errors import InputError, ParameterError
from hybridiag.signals import CONTROL, SENSORS

from . import plant
from .cycle import load_cycle
from .faults import SENSOR_FAULTS, as_faults
from .machines import with_machine
from .sensors import MEASURES, draw_noise

TRUE_SIGNALS = (
    "w_e", "w_mj", "w_em", "w_gb", "w_w", "T_e", "T_c", "T_mj", "T_gb", "T_em",
    "I_em", "U_em", "U_em_f", "I_b", "U_b",
)


def _params(params):
    if params is None:
        from hybridiag.params import load

        return load()
    if isinstance(params, dict):
        return params
    from hybridiag.params import load

    return load(params)


def simulate(cycle, faults=(), seed=0, noise=True, duration=None, params=None, substeps=None,
             with_ledger=False, machine=None):
    """Simulate the truck on ``cycle`` ('ftp75' | 'highway' | CSV path | DataFrame).

    faults: Fault objects or strings 'f_em_R=-0.5@400' | 'f_em_R@400' | 'f_em_R'.
    duration: seconds from the start (None = the whole cycle). substeps: plant steps per
    80 Hz sample (None = params timing.sim_substeps). Returns a DataFrame at 80 Hz; its
    ``attrs["energy"]`` holds the energy ledger (J) of the run. ``with_ledger=True``
    returns (DataFrame, ledger) instead. machine: 'dc' (electricmotor_quasistatic2,
    chapters 4-5) or 'map' (the map-based PMSM of chapter 6); None = params em.model.
    """
    import pandas as pd

    try:
        p = with_machine(_params(params), machine)
    except ParameterError as e:
        raise InputError(str(e)) from None
    cyc = load_cycle(cycle)
    flist = as_faults(faults, p)
    wrong = "f_em_ka" if int(p["em"].get("model", 1)) == 3 else "f_em_k"
    if any(f.name == wrong for f in flist):
        raise InputError(f"fault {wrong} does not exist in the {'map' if wrong == 'f_em_ka' else 'dc'} "
                         f"machine (f_em_ka: DC machine (4.3a), f_em_k: map machine (6.2a))")
    try:
        seed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"seed must be an integer, not {seed!r}") from None
    if seed < 0:
        raise InputError("seed must be >= 0")
    Ts = float(p["timing"]["Ts"])
    t_end = float(cyc["time_s"].iloc[-1]) - float(cyc["time_s"].iloc[0])
    if duration is not None:
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise InputError(f"duration must be a number of seconds, not {duration!r}") from None
        if not math.isfinite(duration) or duration <= 0:
            raise InputError(f"duration must be > 0 s, got {duration}")
        if duration > t_end + Ts / 2:
            raise InputError(f"duration {duration:g} s is longer than the cycle ({t_end:g} s); "
                             "a longer drive needs a longer cycle file")
        t_end = min(t_end, duration)
    N = int(p["timing"]["sim_substeps"] if substeps is None else substeps)
    if N < 1:
        raise InputError(f"substeps must be >= 1, got {N}")
    n = int(math.floor(t_end / Ts + 1e-9)) + 1

    # everything that can be vectorised is, before and after the loop
    t = np.arange(n) * Ts
    tc = cyc["time_s"].to_numpy() - float(cyc["time_s"].iloc[0])
    v_ref = np.minimum(np.interp(t, tc, cyc["speed_mps"].to_numpy()), float(p["driver"]["v_limit"]))
    alpha = np.arctan(np.interp(t, tc, cyc["grade"].to_numpy()))
    nz = draw_noise(n, seed, p, bool(noise))
    k0 = {f.name: int(math.ceil(f.t0 / Ts - 1e-9)) for f in flist}
    events = sorted((k0[f.name], f.name, float(f.size)) for f in flist)

    cols, ledger = plant.run(
        _doubles(v_ref), _doubles(np.sin(alpha)), events,
        _doubles(nz[SENSORS.index("w_e_sens")]), _doubles(nz[SENSORS.index("w_em_sens")]),
        _doubles(nz[SENSORS.index("I_b_sens")]), p, N,
    )

    data = {"t": t, "v": np.asarray(cols["v"]), "v_ref": v_ref,
            "gear": np.asarray(cols["gear"], dtype=np.int64), "soc": np.asarray(cols["soc"])}
    for name in TRUE_SIGNALS:
        if name == "w_gb":
            data[name] = np.asarray(cols["w_w"]) * float(p["chassis"]["u_f"])  # (2.60)
        else:
            data[name] = np.asarray(cols[name])
    for i, s in enumerate(SENSORS):
        data[s] = data[MEASURES[s]] + nz[i]
    for f in flist:
        if f.name in SENSOR_FAULTS:
            s = SENSOR_FAULTS[f.name]
            data[s] = data[s] + np.where(np.arange(n) >= k0[f.name], f.size, 0.0)  # (4.4)
    for c in CONTROL:
        if c != "gear":
            data[c] = np.asarray(cols[c])
    data["alpha"] = alpha
    data["soc_ctrl"] = np.asarray(cols["soc_ctrl"])
    data["m_f_r"] = np.asarray(cols["m_f_r"])
    data["T_req"] = np.asarray(cols["T_req"])
    data["s"] = np.asarray(cols["s"])
    for f in flist:
        data[f.name] = np.where(np.arange(n) >= k0[f.name], f.size, 0.0)
    df = pd.DataFrame(data)
    _check_finite(df)
    df.attrs["energy"] = ledger
    if with_ledger:
        return df, ledger
    return df


def _doubles(x: np.ndarray) -> array:
    """x as an array of C doubles: indexing gives Python floats, as from a list, at 8 B
    a value instead of a list's 32."""
    a = array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return a


def _check_finite(df) -> None:
    """A drive with a non-finite value left the model (a fault too large for it): say
    where, instead of handing NaN to whoever reads the table."""
    first = {}  # column by column: a copy of the whole table would double a long drive's memory
    for c in df.columns:
        if df[c].dtype.kind == "f":
            bad = np.flatnonzero(~np.isfinite(df[c].to_numpy()))
            if bad.size:
                first[c] = int(bad[0])
    if first:
        row = min(first.values())
        cols = [c for c in df.columns if first.get(c) == row]
        t = float(df["t"].iloc[row])
        raise InputError(f"the simulation left its model at t = {t:.3f} s ({', '.join(cols[:4])} not "
                         "finite): a fault or a cycle beyond what the plant can take")
