"""The registry of diagnosis systems: one declaration per system, everything else from it.

A diagnosis system is declared once, in ``hybridiag/data/systems/<name>.toml``: its id,
sensor configuration (4.5), faults, CAN messages and its tests (the inputs each needs,
validity flags, the faults it reacts to, the thesis's nu/J). From the declarations
``tools/gen_systems.py`` generates the C ids and test tables (csrc/hd_ids.h,
csrc/hd_systems.c, csrc/hd_systems.h); the DBC's test-quantity messages, the campaign's
and the CLIs' choices come from :data:`SYSTEMS` here. The residual generator of test
``tN`` of system ``S`` is the C function ``hd_S_tN`` (csrc/hd_S.c), its optional tracker
``hd_S_tN_track``. The recipe: docs/core.md, "Adding a diagnosis system".

The running core describes itself (ids, tests, signatures, sensors come from the
compiled module: :class:`hybridiag.Diagnoser`); this module is what the generators and
the command line read without loading C.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import tomllib

from .errors import InputError
from .signals import DIAG_INPUTS, FAULTS

# Validity flags of a test (csrc/hd_system.h HD_TF_x).
FLAGS = {"gear": "HD_TF_GEAR", "clutch": "HD_TF_CLUTCH", "dynamic": "HD_TF_DYNAMIC",
         "min_gear": "HD_TF_MIN_GEAR"}
TESTS_PER_FRAME = 3  # test quantities per CAN frame (hybridiag.can.dbcgen)
_NAME = re.compile(r"^[a-z][a-z0-9_]{0,15}$")


@dataclass(frozen=True)
class TestSpec:
    name: str                    # t1, t2, ...
    what: str                    # one line: the residual
    needs: tuple[str, ...]       # inputs (DIAG_INPUTS) that must be available
    flags: tuple[str, ...]       # keys of FLAGS
    faults: tuple[str, ...]      # the faults the test reacts to (its signature), FAULTS order
    track: bool                  # has a tracker hd_<sys>_<test>_track
    thesis: dict                 # the thesis's nu, J, sensors (and a note), as transcribed


@dataclass(frozen=True)
class SystemSpec:
    name: str
    id: int                      # HD_SYS_<NAME>, 1..N
    title: str
    source: str                  # where in the thesis
    sensors: tuple[str, ...]     # the sensor configuration (4.5): required input columns
    faults: tuple[str, ...]      # the faults the system isolates, FAULTS order
    can_pgn: int                 # first PGN of its test-quantity frames
    tests: tuple[TestSpec, ...]
    path: Path
    machine: str = "dc"          # the electric machine its model is: "dc" (ch. 4-5) or "map" (ch. 6)
    estimates: bool = False      # its tests report an estimate of their fault (est_<sys>_<t>)

    @property
    def test_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tests)

    @property
    def can_pgns(self) -> tuple[int, ...]:
        n = -(-len(self.tests) // TESTS_PER_FRAME)
        return tuple(range(self.can_pgn, self.can_pgn + n))


def _names(value, known: tuple[str, ...], what: str, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise InputError(f"{where}: {what} must be a list of names")
    bad = [x for x in value if x not in known]
    if bad:
        raise InputError(f"{where}: unknown {what} {', '.join(bad)}")
    if len(set(value)) != len(value):
        raise InputError(f"{where}: {what} lists a name twice")
    return tuple(value)


def _ordered(names: tuple[str, ...], order: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(x for x in order if x in names)


def _test(name: str, d: dict, system_faults: tuple[str, ...], where: str) -> TestSpec:
    where = f"{where} [tests.{name}]"
    unknown = set(d) - {"what", "needs", "flags", "faults", "track", "thesis"}
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    faults = _names(d.get("faults"), FAULTS, "faults", where)
    outside = [f for f in faults if f not in system_faults]
    if outside:
        raise InputError(f"{where}: faults {', '.join(outside)} are not faults of the system")
    if not isinstance(d.get("track", False), bool):
        raise InputError(f"{where}: track must be true or false")
    return TestSpec(
        name=name,
        what=str(d.get("what", "")),
        needs=_ordered(_names(d.get("needs"), DIAG_INPUTS, "needs", where), DIAG_INPUTS),
        flags=_names(d.get("flags", []), tuple(FLAGS), "flags", where),
        faults=_ordered(faults, FAULTS),
        track=d.get("track", False),
        thesis=dict(d.get("thesis", {})),
    )


def load_file(path: Path) -> SystemSpec:
    """One declaration, checked (a clear InputError names the file and the key)."""
    where = str(path)
    try:
        d = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise InputError(f"{where}: {e}") from None
    unknown = set(d) - {"name", "id", "title", "source", "sensors", "faults", "can_pgn", "tests",
                        "machine", "estimates"}
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    name = d.get("name")
    if not isinstance(name, str) or not _NAME.match(name) or Path(path).stem != name:
        raise InputError(f"{where}: name must be the file's stem, lower case [a-z][a-z0-9_]*")
    sid = d.get("id")
    if isinstance(sid, bool) or not isinstance(sid, int) or sid < 1:
        raise InputError(f"{where}: id must be an integer >= 1")
    pgn = d.get("can_pgn")
    if isinstance(pgn, bool) or not isinstance(pgn, int) or not 0xFF00 <= pgn <= 0xFFFF:
        raise InputError(f"{where}: can_pgn must be a proprietary B PGN 0xFF00..0xFFFF")
    faults = _ordered(_names(d.get("faults"), FAULTS, "faults", where), FAULTS)
    tests = d.get("tests")
    if not isinstance(tests, dict) or not tests:
        raise InputError(f"{where}: a system needs [tests.t1] ..")
    if list(tests) != [f"t{i + 1}" for i in range(len(tests))]:
        raise InputError(f"{where}: tests must be t1, t2, .. in order")
    if len(tests) > 32:
        raise InputError(f"{where}: at most 32 tests (one bit each)")
    machine = d.get("machine", "dc")
    if machine not in ("dc", "map"):
        raise InputError(f"{where}: machine must be 'dc' or 'map'")
    estimates = d.get("estimates", False)
    if not isinstance(estimates, bool):
        raise InputError(f"{where}: estimates must be true or false")
    spec = SystemSpec(
        machine=machine, estimates=estimates,
        name=name, id=sid, title=str(d.get("title", name)), source=str(d.get("source", "")),
        sensors=_names(d.get("sensors"), DIAG_INPUTS, "sensors", where),
        faults=faults, can_pgn=pgn,
        tests=tuple(_test(t, v if isinstance(v, dict) else {}, faults, where) for t, v in tests.items()),
        path=Path(path),
    )
    if spec.can_pgns[-1] > 0xFFFF:
        raise InputError(f"{where}: its test frames run past PGN 0xFFFF")
    return spec


def load_dir(directory: Path) -> tuple[SystemSpec, ...]:
    """Every declaration of a directory, in id order; ids must be 1..N, PGNs distinct."""
    specs = sorted((load_file(p) for p in sorted(Path(directory).glob("*.toml"))), key=lambda s: s.id)
    if not specs:
        raise InputError(f"{directory}: no diagnosis system declared (*.toml)")
    if [s.id for s in specs] != list(range(1, len(specs) + 1)):
        raise InputError(f"{directory}: system ids must be 1..{len(specs)}, each once: "
                         + ", ".join(f"{s.name}={s.id}" for s in specs))
    seen: dict[int, str] = {}
    for s in specs:
        for pgn in s.can_pgns:
            if pgn in seen:
                raise InputError(f"{s.path}: PGN {pgn:#x} is {seen[pgn]}'s already")
            seen[pgn] = s.name
    return tuple(specs)


def default_dir() -> Path:
    return Path(str(resources.files("hybridiag") / "data" / "systems"))


@cache
def all_specs() -> tuple[SystemSpec, ...]:
    """The package's declarations, in id order."""
    return load_dir(default_dir())


SYSTEMS: tuple[str, ...] = tuple(s.name for s in all_specs())
"""Names of the package's diagnosis systems, in id order (CLI and campaign choices)."""


def spec(name: str) -> SystemSpec:
    """The declaration of the package's system ``name``."""
    for s in all_specs():
        if s.name == name:
            return s
    raise InputError(f"unknown diagnosis system {name!r} (choose from {', '.join(SYSTEMS)})")


def max_tests(specs: tuple[SystemSpec, ...] | None = None) -> int:
    """HD_MAX_TESTS: tests of the largest system."""
    return max(len(s.tests) for s in (specs or all_specs()))
