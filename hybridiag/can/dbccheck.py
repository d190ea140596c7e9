"""Does a CAN matrix carry what each diagnosis system needs? Checked before a replay.

Each test of a system needs a set of input signals (its declaration in
hybridiag/data/systems/<sys>.toml, from which the C test table is generated:
``hybridiag.systems``); a signal a DBC does not carry under the vocabulary's
name makes those tests invalid for the whole drive. Rather than run a system that
cannot work, :func:`check_systems` refuses it with the list of what is missing and
which tests need it. A DBC that names the signals otherwise is mapped onto the
vocabulary with a signal map (``--signal-map FILE``, TOML)::

    # vocabulary name = the DBC's signal name
    [signals]
    U_b_sens_a = "BattVoltageA"
    w_gb_sens = "GearboxInShaftSpeed"
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..errors import InputError
from ..signals import CONTROL, DIAG_INPUTS, KNOWN, SENSORS

VOCABULARY = frozenset(DIAG_INPUTS) | frozenset(SENSORS) | frozenset(CONTROL) | frozenset(KNOWN)


def load_signal_map(path: str | os.PathLike) -> dict[str, str]:
    """{DBC name: vocabulary name} from a TOML file with a ``[signals]`` table of
    ``vocabulary_name = "DBC name"``; one-line errors for anything else."""
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise InputError(f"--signal-map {path}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"--signal-map {path}: not TOML: {e}") from None
    table = data.get("signals")
    if not isinstance(table, dict) or not table:
        raise InputError(f"--signal-map {path}: needs a [signals] table of vocabulary_name = \"DBC name\"")
    out: dict[str, str] = {}
    for ours, theirs in table.items():
        if ours not in VOCABULARY:
            raise InputError(f"--signal-map {path}: {ours!r} is not a signal of the vocabulary "
                             f"(hybridiag.signals; e.g. {', '.join(DIAG_INPUTS[:4])})")
        if not isinstance(theirs, str) or not theirs:
            raise InputError(f"--signal-map {path}: {ours} must name the DBC's signal as a string")
        if theirs in out:
            raise InputError(f"--signal-map {path}: {theirs} is mapped twice")
        out[theirs] = ours
    return out


@dataclass(frozen=True)
class SystemCheck:
    system: str
    needed: tuple[str, ...]              # every signal some test needs, vocabulary order
    missing: dict[str, tuple[str, ...]]  # signal -> tests that need it

    @property
    def ok(self) -> bool:
        return not self.missing

    def line(self) -> str:
        if self.ok:
            return f"{self.system}: all {len(self.needed)} signals found"
        miss = "; ".join(f"{s} (tests {', '.join(t)})" for s, t in self.missing.items())
        found = [s for s in self.needed if s not in self.missing]
        return (f"{self.system}: missing {miss}; found {len(found)} of {len(self.needed)}: "
                f"{', '.join(found)}")


def check(codec, systems) -> list[SystemCheck]:
    """What each system needs and whether the DBC's plant messages carry it."""
    from ..systems import spec

    carried = {s.name for m in codec.plant_messages() for s in m.signals}
    out = []
    for system in systems:
        needs = {t.name: t.needs for t in spec(system).tests}
        needed = tuple(x for x in DIAG_INPUTS if any(x in v for v in needs.values()))
        missing = {x: tuple(t for t, v in needs.items() if x in v) for x in needed if x not in carried}
        out.append(SystemCheck(system, needed, missing))
    return out


def check_systems(codec, systems, what: str = "DBC") -> list[SystemCheck]:
    """:func:`check`, and an InputError naming every gap when a system cannot run."""
    got = check(codec, systems)
    bad = [c for c in got if not c.ok]
    if bad:
        unused = sorted({s.name for m in codec.plant_messages() for s in m.signals} - VOCABULARY)
        hint = (f"; the DBC's other signals: {', '.join(unused[:12])}{' ...' if len(unused) > 12 else ''}"
                if unused else "")
        raise InputError(f"{what} {codec.path}: cannot run " + " | ".join(c.line() for c in bad)
                         + hint + " (map its names with --signal-map FILE)")
    return got
