"""The command line: one-line errors, never a traceback."""

import subprocess
import sys


def run(*args):
    return subprocess.run([sys.executable, "-m", "hybridiag", *args], capture_output=True, text=True)


def test_unknown_command_is_one_line_error():
    r = run("nonsense")
    assert r.returncode != 0
    assert "unknown command" in r.stderr
    assert "Traceback" not in r.stderr


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0
    for name in ("sim", "ecu", "plant", "hil", "replay", "campaign", "demo"):
        assert name in r.stdout


def test_option_errors_are_one_line():
    for args in (["sim", "--seed", "abc", "--out", "x.parquet"], ["campaign"], ["replay", "--jobs", "x"]):
        r = run(*args)
        assert r.returncode == 2, args
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "error:" in lines[0], (args, r.stderr)
