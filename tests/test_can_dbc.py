"""The CAN matrix: generated file up to date, complete, J1939-shaped, fine enough."""

from __future__ import annotations

import math

import cantools
import pytest

from hybridiag import signals as S
from hybridiag.can import dbcgen
from hybridiag.can.codec import Codec, bus_load, dbc_path
from hybridiag.params import load
from hybridiag.systems import SYSTEMS


def test_dbc_file_is_generated_from_dbcgen():
    assert dbc_path().read_text() == dbcgen.render(), "run: python -m hybridiag.can.dbcgen"


def test_cantools_loads_it_strictly_as_j1939():
    db = cantools.database.load_file(str(dbc_path()), strict=True)
    for m in db.messages:
        assert m.is_extended_frame and m.protocol == "j1939", m.name


def test_every_diagnosis_input_and_output_is_in_the_dbc():
    c = Codec.default()
    names = set(c.signal_message)
    assert set(S.DIAG_INPUTS) <= names
    assert set(S.SENSORS) | set(S.CONTROL) <= names
    assert set(S.KNOWN) <= names
    for system in SYSTEMS:
        tests = list(load()["diagnosis"][system])
        for t in tests:
            for p in ("Tn", "alarm", "valid"):
                assert f"{p}_{system}_{t}" in names
    from hybridiag import Diagnoser
    for system in SYSTEMS:          # what the runtime publishes, column for column
        published = [c for c in Diagnoser(system).columns() if c.startswith(("Tn_", "alarm_", "valid_"))]
        assert published and set(published) <= names


def test_inputs_are_cyclic_at_Ts_and_proprietary_ones_have_counter_and_checksum():
    c = Codec.default()
    Ts = load()["timing"]["Ts"]
    for m in c.plant_messages():
        assert m.cycle_s == pytest.approx(Ts)
        if 0xFF00 <= m.pgn <= 0xFFFF:
            assert m.counter is not None and m.crc is not None, m.name
    assert c.by_name["EEC1"].pgn == 61444 and c.by_name["ETC2"].pgn == 61445
    assert c.by_name["DM1"].pgn == 65226 and c.by_name["DM11"].pgn == 65235
    eec1 = c.db.get_message_by_name("EEC1").get_signal_by_name("w_e_sens")
    assert eec1.spn == 190 and eec1.scale == pytest.approx(0.125 * 2 * math.pi / 60)


def test_quantisation_well_under_sensor_noise():
    # noise std = sqrt(power / Ts); quantisation std = q / sqrt(12): ask < 5 % of it
    p = load()
    Ts = p["timing"]["Ts"]
    c = Codec.default()
    for name, power in p["sensors"]["noise_power"].items():
        q = c.signal_message[name].signal(name).quantum
        assert q / math.sqrt(12) < 0.05 * math.sqrt(power / Ts), name


def test_bus_load_fits_500k():
    bl = bus_load()
    assert bl["load"] < 0.35
    assert dbcgen.BITRATE == 500_000
