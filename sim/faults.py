"""Faults of Table 4.1 by name: parameter faults (4.3) and sensor offsets (4.4).

``parse_fault`` reads 'f_em_R=-0.5@400', 'f_em_R@400' (size from params faults.size)
and 'f_em_R' (size and onset t_onset from params).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hybridiag.errors import InputError
from hybridiag.signals import FAULTS

# which signal a sensor fault offsets (4.4); the other faults act on parameters (4.3)
SENSOR_FAULTS = {
    "f_em_U_sens": "U_em_sens",
    "f_b_U_sens_a": "U_b_sens_a",
    "f_b_U_sens_b": "U_b_sens_b",
    "f_gb_w_sens": "w_gb_sens",
}
PARAMETER_FAULTS = ("f_em_ka", "f_em_R", "f_pe", "f_b_sc", "f_em_k")


@dataclass(frozen=True)
class Fault:
    """One fault: its name (hybridiag.signals.FAULTS), size and onset t0 (s)."""

    name: str
    size: float
    t0: float


def _number(text: str, what: str, spec: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"fault '{spec}': {what} '{text}' is not a number") from None
    if not math.isfinite(x):
        raise InputError(f"fault '{spec}': {what} must be finite")
    return x


def _unknown(name: str) -> InputError:
    return InputError(f"unknown fault '{name}' (valid: {', '.join(FAULTS)})")


def parse_fault(text: str, params: dict | None = None) -> Fault:
    """'NAME[=SIZE][@T0]' -> Fault; defaults from params faults.size (Table 4.1, t_onset)."""
    if params is None:
        from hybridiag.params import load

        params = load()
    spec = str(text).strip()
    rest, at, t0s = spec.partition("@")
    name, eq, sizes = rest.partition("=")
    name = name.strip()
    if name not in FAULTS:
        raise _unknown(name)
    defaults = params["faults"]["size"]
    size = _number(sizes.strip(), "size", spec) if eq else float(defaults[name])
    t0 = _number(t0s.strip(), "onset", spec) if at else float(defaults["t_onset"])
    return validate(Fault(name, size, t0), params)


def validate(f: Fault, params: dict) -> Fault:
    """The same fault, checked: known name, finite size, onset >= 0, a size the model can take."""
    if f.name not in FAULTS:
        raise _unknown(f.name)
    size, t0 = float(f.size), float(f.t0)
    if not (math.isfinite(size) and math.isfinite(t0)):
        raise InputError(f"fault {f.name}: size and onset must be finite")
    if t0 < 0:
        raise InputError(f"fault {f.name}: onset {t0} s is negative")
    rng = params["faults"].get("range", {}).get(f.name)
    if rng is not None and not rng[0] <= size <= rng[1]:
        raise InputError(f"fault {f.name}: size {size:g} is outside [{rng[0]:g}, {rng[1]:g}], "
                         "the sizes the plant model can take")
    if f.name == "f_b_sc":
        n = round((1.0 + size) * int(params["battery"]["n_cells"]))
        if n < 1:
            raise InputError(f"fault f_b_sc: size {size} leaves no cell in the battery")
    return Fault(f.name, size, t0)


def as_faults(faults, params: dict) -> list[Fault]:
    """Fault objects and 'NAME=SIZE@T0' strings -> validated Faults, each name at most once."""
    if isinstance(faults, (str, Fault)):
        faults = [faults]
    out: list[Fault] = []
    for f in faults:
        if isinstance(f, str):
            f = parse_fault(f, params)
        elif isinstance(f, Fault):
            f = validate(f, params)
        else:
            raise InputError("a fault must be a Fault or a string like 'f_em_R=-0.5@400', "
                             f"not {type(f).__name__}")
        if any(g.name == f.name for g in out):
            raise InputError(f"fault {f.name} given twice")
        out.append(f)
    return out
