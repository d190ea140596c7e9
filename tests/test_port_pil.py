"""The ECU porting kit (port/): the PIL runner's x86 build computes what the package's
cffi core computes, bit for bit; the comparison names the field that differs; and, where
the ARM toolchain and qemu are installed, the emulated Cortex-M4F matches the x86 build.

The full check (cross build of every file, budgets, MISRA) is `make port-check`, which
.ci/run runs after installing the toolchain; this file keeps the pieces honest in the
ordinary suite.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridiag.systems import SYSTEMS

ROOT = Path(__file__).resolve().parent.parent
PIL = ROOT / "port" / "pil"
CSRC = ROOT / "csrc"
HOST_CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-Wall", "-Wextra", "-Wconversion",
               "-Werror"]
N_SYS = len(SYSTEMS)  # every declared system runs side by side (pil_runner.c)
N_TESTS = int(re.search(r"#define HD_MAX_TESTS (\d+)", (CSRC / "hd_ids.h").read_text()).group(1))
STEP_BYTES = 4 * (3 * N_TESTS + 5)  # r, T, Tn per test slot; valid, alarm, diag, diag_status, dtc


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"port_{name}", PIL / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(PIL))
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def host_runner(tmp_path_factory) -> Path:
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    exe = tmp_path_factory.mktemp("pil") / "pil_runner_host"
    subprocess.run(["cc", *HOST_CFLAGS, f"-I{CSRC}", f"-I{PIL}", "-o", str(exe), str(PIL / "pil_runner.c"),
                    *map(str, sorted(CSRC.glob("*.c"))), "-lm"], check=True)
    return exe


@pytest.fixture(scope="module")
def step_run(host_runner, tmp_path_factory):
    vectors = _load("vectors")
    d = tmp_path_factory.mktemp("vec")
    vec, out = d / "steps.vec", d / "x86.bin"
    w = vectors.ci_vectors(vec, seconds=75.0, frames=False)
    subprocess.run([str(host_runner), str(vec), str(out)], check=True, capture_output=True)
    return w, vec, out


def _runner_steps(out: Path, ops) -> np.ndarray:
    """The runner's step outputs as uint32 words [step, system, field]."""
    data = out.read_bytes()
    pos, steps = 16, []
    for op in ops:
        if op[0] == "K":
            assert data[pos:pos + 1] == b"k"
            assert np.frombuffer(data, "<i4", N_SYS, pos + 1).tolist() == [0] * N_SYS
            pos += 1 + 4 * N_SYS
        elif op[0] == "S":
            n = len(op[1])
            rec = np.frombuffer(data, "u1", n * (1 + N_SYS * STEP_BYTES), pos).reshape(n, -1)
            assert (rec[:, 0] == ord("s")).all()
            steps.append(np.ascontiguousarray(rec[:, 1:]).view("<u4").reshape(n, N_SYS, -1))
            pos += rec.size
    assert pos == len(data), "the runner wrote more than the steps"
    return np.concatenate(steps)


def _package_steps(ops) -> np.ndarray:
    """The same records through hybridiag's cffi core (the package's x86 build)."""
    from hybridiag import Diagnoser
    from hybridiag.signals import DIAG_INPUTS

    diags, rows = None, []
    for op in ops:
        if op[0] == "K":
            diags = [Diagnoser(s) for s in SYSTEMS]
        elif op[0] == "R":
            for d in diags:
                d.reset()
        elif op[0] == "C":
            for d in diags:
                d.clear_dtc()
        elif op[0] == "S":
            x, valid = op[1], op[2]
            per_sys = []
            for d in diags:
                inp = np.zeros(len(x), dtype=d._in_dtype)
                for i, name in enumerate(DIAG_INPUTS):
                    inp[name] = x[:, i]
                inp["valid"] = valid
                o = d._run_packed(inp)
                words = [o[q].view("<u4").reshape(len(x), -1) for q in ("r", "T", "Tn")]
                words += [o[q].astype("<u4", copy=False).view("<u4").reshape(-1, 1)
                          for q in ("valid", "alarm", "diag")]
                words += [o["diag_status"].view("<u4").reshape(-1, 1), o["dtc"].view("<u4").reshape(-1, 1)]
                per_sys.append(np.concatenate(words, axis=1))
            rows.append(np.stack(per_sys, axis=1))
    return np.concatenate(rows)


def test_host_runner_equals_the_package_core_bit_for_bit(step_run):
    w, _, out = step_run
    got, want = _runner_steps(out, w.ops), _package_steps(w.ops)
    assert got.shape == want.shape
    diff = np.argwhere(got != want)
    assert diff.size == 0, f"first difference [step, system, field] {diff[0].tolist()}"


def test_vectors_drive_every_path(step_run):
    """Not a vacuous comparison: alarms, DTCs, DM11, invalid tests and rejected inputs occur."""
    w, _, out = step_run
    o = _runner_steps(out, w.ops)
    k = 3 * N_TESTS  # after r, T, Tn: valid, alarm, diag, diag_status, dtc
    valid, alarm, dtc = o[:, :, k], o[:, :, k + 1], o[:, :, k + 4]
    from hybridiag.systems import all_specs

    # the vectors drive the DC machine: a system of the map machine (ds4) sees no fault of
    # its own there, so only its alarms and invalid spans are required
    dc = {sp.id - 1 for sp in all_specs() if sp.machine == "dc"}
    for s in range(N_SYS):
        assert alarm[:, s].any(), f"system {s + 1}: no alarm"
        assert s not in dc or dtc[:, s].any(), f"system {s + 1}: no confirmed DTC"
        assert (valid[:, s] == 0).any(), f"system {s + 1}: never invalid"
    kinds = [op[0] for op in w.ops]
    assert kinds.count("C") == 1 and kinds.count("R") == 1
    k_dm11 = sum(len(op[1]) for op in w.ops[: kinds.index("C")] if op[0] == "S")
    assert dtc[k_dm11 - 1].any() and not dtc[k_dm11].any(), "DM11 clears confirmed DTCs"
    x = np.concatenate([op[1] for op in w.ops if op[0] == "S"])
    assert np.isnan(x).any() and np.isinf(x).any() and (np.abs(x) >= 1e7).any()


def test_a_flipped_bit_is_named(step_run, tmp_path):
    """The comparison reports the record, system and field of a difference."""
    pil = _load("pil")
    _, _, out = step_run
    other = tmp_path / "board.bin"
    data = bytearray(out.read_bytes())
    k_len = 1 + 4 * N_SYS
    # step 5, ds2, alarm
    off = 16 + k_len + 5 * (1 + N_SYS * STEP_BYTES) + 1 + STEP_BYTES + 4 * (3 * N_TESTS + 1)
    data[off] ^= 0x01
    other.write_bytes(bytes(data))
    assert pil.first_difference(out, other) == off
    with pytest.raises(pil.PilError, match=r"step record 6, system ds2, alarm"):
        pil.compare(out, other)
    assert pil.first_difference(out, out) is None


def _board_ready() -> str | None:
    for tool in ("arm-none-eabi-gcc", "qemu-system-arm", "make"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (make port-check names the packages)"
    return None


@pytest.mark.skipif(_board_ready() is not None, reason=str(_board_ready()))
def test_board_equals_x86(step_run, tmp_path):
    """The emulated Cortex-M4F (qemu mps2-an386) answers what the x86 build answers."""
    pil = _load("pil")
    build = ROOT / "port" / "build"
    subprocess.run(["make", "-s", "-C", str(ROOT / "port"), "elf"], check=True, capture_output=True)
    _, vec, out = step_run
    board = tmp_path / "board.bin"
    text = pil.run_board(build, vec, board)
    pil.compare(out, board)
    b = pil.parse_board(text)
    assert b["ds1"]["calls"] == b["all"]["calls"] > 0
    assert 0 < b["all"]["insn_mean"] < 100_000
