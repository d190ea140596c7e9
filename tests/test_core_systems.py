"""The system registry: the checked-in C is what tools/gen_systems.py makes of the
declarations, the compiled core reports them, and a bad declaration is a one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest
from tool_modules import load_tool

from hybridiag import InputError, systems
from hybridiag._core import load_core
from hybridiag.can.codec import Codec
from hybridiag.runtime import core_systems
from hybridiag.signals import DIAG_INPUTS, FAULTS

ROOT = Path(__file__).resolve().parent.parent


def _gen():
    return load_tool("gen_systems")


def test_generated_tables_are_up_to_date(tmp_path):
    files = _gen().generate(tmp_path)
    assert {f.name for f in files} == {"hd_ids.h", "hd_input.h", "hd_registry.h", "hd_registry.c"}
    for f in files:
        stale = f"csrc/{f.name} is stale: run tools/gen_systems.py"
        assert f.read_text() == (ROOT / "csrc" / f.name).read_text(), stale


@pytest.mark.parametrize("precision", ["float", "double"])
def test_core_constants_are_the_declarations(precision):
    ffi, lib = load_core(precision)
    assert core_systems(lib) == {s.name: s.id for s in systems.all_specs()}
    assert lib.HD_N_SYSTEMS == len(systems.SYSTEMS)
    assert lib.HD_MAX_TESTS == max(len(s.tests) for s in systems.all_specs())
    assert lib.HD_N_INPUTS == len(DIAG_INPUTS) and lib.HD_N_FAULTS == len(FAULTS)
    # hd_input's fields are the input list, in order, one hd_real each
    fields = [name for name, _ in ffi.typeof("hd_input").fields]
    assert fields == [*DIAG_INPUTS, "valid"]
    assert [ffi.offsetof("hd_input", f) for f in DIAG_INPUTS] == \
        [i * ffi.sizeof("hd_real") for i in range(len(DIAG_INPUTS))]
    for i, name in enumerate(DIAG_INPUTS):
        assert getattr(lib, "HD_IN_" + name.upper()) == i
    sensors = ffi.new("uint32_t *")
    for s in systems.all_specs():
        assert lib.hd_system_sensors(s.id, sensors) == lib.HD_OK
        assert sensors[0] == sum(1 << DIAG_INPUTS.index(x) for x in s.sensors)
    assert lib.hd_system_sensors(len(systems.SYSTEMS) + 1, sensors) == lib.HD_ERR_ARG


def test_dbc_test_messages_are_the_declarations():
    codec = Codec.default()
    for s in systems.all_specs():
        msgs = codec.diag_messages(s.name)
        assert [m.pgn for m in msgs] == list(s.can_pgns) + list(s.size_pgns)
        names = [sig.name for m in msgs for sig in m.signals]
        assert [n for n in names if n.startswith("Tn_")] == [f"Tn_{s.name}_{t}" for t in s.test_names]
        # the size frames carry exactly the declared estimators, in FAULTS order
        assert [n for n in names if n.startswith("size_")] == [f"size_{s.name}_{z.fault}" for z in s.sizes]


def _write(d: Path, name: str, text: str) -> None:
    d.mkdir(exist_ok=True)
    (d / f"{name}.toml").write_text(text)


GOOD = """name = "{name}"
id = {id}
sensors = ["U_b_sens_a"]
faults = ["f_b_U_sens_a"]
can_pgn = {pgn}
[tests.t1]
needs = ["U_b_sens_a", "U_b_sens_b"]
faults = ["f_b_U_sens_a"]
"""


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace('"U_b_sens_b"]', '"U_b_sens_c"]'), "unknown needs U_b_sens_c"),
    (lambda t: t[:-len('"f_b_U_sens_a"]\n')] + '"f_pe"]\n', "faults f_pe are not faults of the system"),
    (lambda t: t.replace("[tests.t1]", "[tests.t2]"), "t1, t2, .. in order"),
    (lambda t: t.replace("id = 1", "id = 2"), "ids must be 1..1"),
    (lambda t: t.replace("can_pgn = 65280", "can_pgn = 12"), "proprietary B PGN"),
    (lambda t: t + 'flags = ["sometimes"]\n', "unknown flags sometimes"),
    (lambda t: t + "colour = 1\n", "unknown key(s) colour"),
])
def test_bad_declaration_is_one_clear_error(tmp_path, edit, message):
    _write(tmp_path, "tiny", edit(GOOD.format(name="tiny", id=1, pgn=0xFF00)))
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        systems.load_dir(tmp_path)


def test_overlapping_pgns_and_file_names(tmp_path):
    _write(tmp_path, "one", GOOD.format(name="one", id=1, pgn=0xFF00))
    _write(tmp_path, "two", GOOD.format(name="two", id=2, pgn=0xFF00))
    with pytest.raises(InputError, match="PGN 0xff00 is one's already"):
        systems.load_dir(tmp_path)
    _write(tmp_path / "x", "three", GOOD.format(name="four", id=1, pgn=0xFF00))
    with pytest.raises(InputError, match="file's stem"):
        systems.load_dir(tmp_path / "x")
