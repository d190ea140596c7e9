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
