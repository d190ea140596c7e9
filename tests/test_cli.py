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


def test_replay_sets_its_process_defaults_unless_the_user_did():
    """replay turns numpy's huge pages and pyarrow's mimalloc pool off before they load
    (hybridiag/cli.py _STREAMING); a value the user set is kept."""
    import os

    code = ("import os\nfrom hybridiag.cli import main\n"
            "try:\n    main(['replay', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(os.environ['NUMPY_MADVISE_HUGEPAGE'], os.environ['ARROW_DEFAULT_MEMORY_POOL'])")
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMPY_MADVISE_HUGEPAGE", "ARROW_DEFAULT_MEMORY_POOL")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["0", "system"]
    env["ARROW_DEFAULT_MEMORY_POOL"] = "jemalloc"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.stdout.split()[-2:] == ["0", "jemalloc"]
