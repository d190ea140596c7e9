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
from pathlib import Path

from .errors import InputError
from .params import PACKAGE_DIR, toml_loads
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


# How a fault enters the residual of the test that estimates its size (csrc/hd_system.h
# HD_SZ_x; docs/sizes.md): r = s f ("linear"), r = s (1/(1 + f) - 1) ("ratio"), or the
# test's own observer estimates it ("observer", DS4), or r = s f + s2 f^2 ("quadratic");
# "offset": r = s f with a constant s = +1 or -1 (a sensor offset entering the residual
# as it is), linear in the C table, its regressor one of two in the generated registry.
SIZE_FORMS = {"linear": "HD_SZ_LINEAR", "ratio": "HD_SZ_RATIO", "observer": "HD_SZ_OBSERVER",
              "quadratic": "HD_SZ_QUADRATIC", "offset": "HD_SZ_LINEAR"}
SIZES_PER_FRAME = 3  # size estimates per CAN frame (hybridiag.can.dbcgen)


@dataclass(frozen=True)
class SizeSpec:
    fault: str                   # the fault whose size is estimated
    test: str                    # the test whose residual (or observer) estimates it
    form: str                    # key of SIZE_FORMS
    how: str                     # one line: the regressor s
    regressor: str = ""          # the C regressor the table calls: hd_<sys>_s_<fault> of its own
    #                              system, or another system's it names (ds2i uses DS2's); "" observer
    own: bool = True             # this system's csrc/hd_<sys>.c defines the regressor
    s: int = 0                   # "offset": the constant regressor, +1 or -1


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
    synchronous: bool = False    # valid on synchronous samples only (not through a real-timing bus)
    sizes: tuple[SizeSpec, ...] = ()  # fault size estimators (size_<sys>_<fault>), FAULTS order
    size_pgn: int | None = None  # first PGN of its size frames (HD_<SYS>_S1 ..)

    @property
    def test_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tests)

    @property
    def size_pgns(self) -> tuple[int, ...]:
        if not self.sizes or self.size_pgn is None:
            return ()
        n = -(-len(self.sizes) // SIZES_PER_FRAME)
        return tuple(self.size_pgn + k for k in range(n))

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


def regressor_name(system: str, fault: str) -> str:
    """The C fault size regressor a system defines for a fault: hd_ds1_s_em_R for f_em_R."""
    return f"hd_{system}_s_{fault[2:]}"


def _sizes(d, system_faults: tuple[str, ...], tests: tuple[TestSpec, ...],
           where: str, system: str = "") -> tuple[SizeSpec, ...]:
    """[sizes]: fault = { test = "tN", form = "linear" | "ratio" | "quadratic" | "observer",
    how = "..", regressor = "hd_<other>_s_<fault>" (optional: another system's regressor of
    the same fault and form, which load_dir checks; default this system's own) }, or
    fault = { test = "tN", form = "offset", s = 1 | -1, how = ".." } (no regressor to write)."""
    where = f"{where} [sizes]"
    if not isinstance(d, dict):
        raise InputError(f"{where}: must be a table of fault = {{ test, form }}")
    by_name = {t.name: t for t in tests}
    out = []
    for fault, v in d.items():
        if fault not in system_faults:
            raise InputError(f"{where}: {fault} is not a fault of the system")
        if not isinstance(v, dict) or set(v) - {"test", "form", "how", "regressor", "s"}:
            raise InputError(f"{where}: {fault} must be {{ test = \"tN\", form = .., how = .., "
                             "regressor = .. }")
        t = by_name.get(v.get("test"))
        if t is None:
            raise InputError(f"{where}: {fault}: test must be one of {', '.join(by_name)}")
        # an observer's own fault is not in its test's signature (Table 6.1)
        if fault not in t.faults and v.get("form") != "observer":
            raise InputError(f"{where}: {fault}: {t.name} does not react to it (its signature)")
        form = v.get("form")
        if form not in SIZE_FORMS:
            raise InputError(f"{where}: {fault}: form must be one of {', '.join(SIZE_FORMS)}")
        own = regressor_name(system, fault)
        reg = v.get("regressor", own)
        if ("s" in v) != (form == "offset") or (form == "offset" and (
                type(v["s"]) is not int or v["s"] not in (1, -1))):
            raise InputError(f"{where}: {fault}: s = 1 or s = -1 goes with form = \"offset\", and "
                             "only with it")
        if form in ("observer", "offset"):
            if "regressor" in v:
                raise InputError(f"{where}: {fault}: an {form} estimate has no regressor to name")
            reg = ""
        elif not isinstance(reg, str) or not re.fullmatch(rf"hd_[a-z][a-z0-9_]*_s_{re.escape(fault[2:])}",
                                                            reg):
            raise InputError(f"{where}: {fault}: regressor must name a regressor of {fault}, "
                             f"hd_<system>_s_{fault[2:]}")
        out.append(SizeSpec(fault, t.name, form, str(v.get("how", "")), reg, reg == own,
                            int(v.get("s", 0))))
    if sum(z.form == "quadratic" for z in out) > 1:
        raise InputError(f"{where}: at most one quadratic estimator per system (hd_size_quad)")
    return tuple(sorted(out, key=lambda z: FAULTS.index(z.fault)))


def load_file(path: Path) -> SystemSpec:
    """One declaration, checked (a clear InputError names the file and the key)."""
    where = str(path)
    try:
        d = toml_loads(Path(path).read_bytes())
    except (OSError, ValueError) as e:  # ValueError: tomllib.TOMLDecodeError, UnicodeDecodeError
        raise InputError(f"{where}: {e}") from None
    unknown = set(d) - {"name", "id", "title", "source", "sensors", "faults", "can_pgn", "tests",
                        "machine", "estimates", "sizes", "size_pgn", "synchronous"}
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
    synchronous = d.get("synchronous", False)
    if not isinstance(synchronous, bool):
        raise InputError(f"{where}: synchronous must be true or false")
    test_specs = tuple(_test(t, v if isinstance(v, dict) else {}, faults, where) for t, v in tests.items())
    sizes = _sizes(d.get("sizes", {}), faults, test_specs, where, name)
    size_pgn = d.get("size_pgn")
    if sizes and (isinstance(size_pgn, bool) or not isinstance(size_pgn, int)
                  or not 0xFF00 <= size_pgn <= 0xFFFF):
        raise InputError(f"{where}: a system with [sizes] needs size_pgn, a proprietary B PGN 0xFF00..0xFFFF")
    spec = SystemSpec(
        machine=machine, estimates=estimates, synchronous=synchronous, sizes=sizes,
        size_pgn=size_pgn if sizes else None,
        name=name, id=sid, title=str(d.get("title", name)), source=str(d.get("source", "")),
        sensors=_names(d.get("sensors"), DIAG_INPUTS, "sensors", where),
        faults=faults, can_pgn=pgn,
        tests=test_specs,
        path=Path(path),
    )
    if spec.can_pgns[-1] > 0xFFFF or (spec.size_pgns and spec.size_pgns[-1] > 0xFFFF):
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
    # a regressor another system names must be one that system defines, of the same form
    defined = {z.regressor: z.form for s in specs for z in s.sizes if z.own and z.regressor}
    for s in specs:
        for z in s.sizes:
            if z.regressor and not z.own and defined.get(z.regressor) != z.form:
                raise InputError(f"{s.path} [sizes]: {z.fault}: no system defines a {z.form} regressor "
                                 f"{z.regressor}")
    seen: dict[int, str] = {}
    for s in specs:
        for pgn in s.can_pgns + s.size_pgns:
            if pgn in seen:
                raise InputError(f"{s.path}: PGN {pgn:#x} is {seen[pgn]}'s already")
            seen[pgn] = s.name
    return tuple(specs)


def default_dir() -> Path:
    return PACKAGE_DIR / "data" / "systems"


@cache
def all_specs() -> tuple[SystemSpec, ...]:
    """The package's declarations, in id order."""
    return load_dir(default_dir())


SYSTEMS: tuple[str, ...] = tuple(s.name for s in all_specs())
"""Names of the package's diagnosis systems, in id order (CLI and campaign choices)."""


def systems_for(machine: str = "dc") -> tuple[str, ...]:
    """The package's systems whose model is ``machine`` ('dc' or 'map'), in id order: what
    ``--system all`` runs on a log of that truck (ds1-ds3 and ds2i model the DC machine of
    chapters 4-5; ds4 the map machine of chapter 6, whose observers alarm on a DC truck)."""
    return tuple(s.name for s in all_specs() if s.machine == machine)


def spec(name: str) -> SystemSpec:
    """The declaration of the package's system ``name``."""
    for s in all_specs():
        if s.name == name:
            return s
    raise InputError(f"unknown diagnosis system {name!r} (choose from {', '.join(SYSTEMS)})")


def max_tests(specs: tuple[SystemSpec, ...] | None = None) -> int:
    """HD_MAX_TESTS: tests of the largest system."""
    return max(len(s.tests) for s in (specs or all_specs()))
