"""A user's DBC that is malformed, or does not describe the log, is one clear line."""

from __future__ import annotations

import re

import pytest

from hybridiag.can.codec import Codec, dbc_path
from hybridiag.cli import main
from hybridiag.errors import InputError
from hybridiag.formats.writers import write_frames

SRC = dbc_path().read_text()


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    from hybridiag.sim import simulate

    df = simulate("ftp75", faults=["f_em_R=-0.5@20"], seed=3, duration=60)
    p = tmp_path_factory.mktemp("dbc") / "d.log"
    write_frames(Codec.default().encode(df), p)
    return p


def _write(tmp_path, text, name="user.dbc", encoding="utf-8"):
    p = tmp_path / name
    p.write_text(text, encoding=encoding)
    return p


@pytest.mark.parametrize("edit,words", [
    (lambda s: s.replace("(0.05,-1600)", "(0,-1600)", 1), "scale"),
    (lambda s: s.replace("[-1600|1612.75]", "[-1600|-1612.75]", 1), "holds no raw value"),
    (lambda s: s.replace("(0.05,-1600)", "(0.05,nan)", 1), "cannot load DBC"),
    (lambda s: s.replace("BO_ ", "BO_X ", 1), "cannot load DBC"),
])
def test_malformed_values_are_one_line(tmp_path, capsys, log, edit, words):
    dbc = _write(tmp_path, edit(SRC))
    with pytest.raises(InputError, match=words):
        Codec(dbc)
    assert main(["replay", str(log), "--dbc", str(dbc)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "internal error" not in err, err


def test_another_suffix_is_refused_in_one_line(tmp_path):
    with pytest.raises(InputError, match="must be a .dbc file"):
        Codec(_write(tmp_path, SRC, "user.txt"))


def test_a_utf8_byte_order_mark_is_read_through(tmp_path):
    c = Codec(_write(tmp_path, "\ufeff" + SRC))
    assert [m.name for m in c.messages] == [m.name for m in Codec.default().messages]


def test_counter_and_checksum_swapped_is_not_a_diagnosis(tmp_path, capsys, log):
    # the counter's bits read as the checksum: most frames fail it, so the DBC does not
    # describe the log, and the few that pass must not make verdicts
    text = re.sub(r"(_cnt : )56\|4", r"\g<1>60|4", SRC)
    text = re.sub(r"(_crc : )60\|4", r"\g<1>56|4", text)
    dbc = _write(tmp_path, text)
    rc = main(["replay", str(log), "--dbc", str(dbc), "--system", "ds1"])
    err = capsys.readouterr().err
    assert rc == 2 and "does not match the log" in err and "checksum" in err, err
