"""SocketCAN scenarios on vcan0 (marked ``vcan``; slow).

This machine's kernel has no CAN, so the scenarios run inside ``vcan-vm`` (a qemu guest
with vcan0; ../shared/tools/vcan-vm beside the repo, or the project's tools/vcan_vm)
unless vcan0 exists here. One guest run does both, to pay the boot once:

1. ``hybridiag hil`` over vcan0: the plant is a second process, as fast as possible with
   flow control; the ECU's record of the bus and its verdicts come back.
2. A candump log of a short cycle of our own (12 s, fault at 3 s) replayed by can-utils'
   ``canplayer`` onto vcan0 while ``hybridiag ecu`` listens.

The host then checks: the fault is isolated and confirmed, the live verdicts equal the
replay of the recorded log sample for sample, and the DM1 sequence equals the one an
ECU node gives offline on the very frames canplayer sent.

Run as a script (``python tests/test_can_vcan.py guest DIR``) it is the guest side.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
FAULT = "f_em_U_sens=20@3"
CYCLE_S = 12
SYSTEM = "ds1"

pytestmark = pytest.mark.vcan


def _cycle_csv(path: Path) -> None:
    t = np.arange(0, CYCLE_S + 1)
    v = np.clip(np.minimum(t / 2.0, (CYCLE_S - t) / 2.0), 0, 5.0)
    path.write_text("time_s,speed_mps\n" + "".join(f"{a},{b:.3f}\n" for a, b in zip(t, v)))


def _vm_tool() -> Path | None:
    for p in (ROOT.parent / "shared" / "tools" / "vcan-vm", ROOT / "tools" / "vcan_vm"):
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


def _plant_log(d: Path) -> None:
    """Plant frames only, as a candump -L log on 'can0' (canplayer maps it to vcan0)."""
    from hybridiag.sim import simulate

    from hybridiag.can.codec import Codec
    from hybridiag.formats.writers import write_frames

    df = simulate(str(d / "cycle.csv"), faults=[FAULT], seed=3)
    write_frames(Codec.default().encode(df), d / "plant.log")


# ---- guest side ---------------------------------------------------------------------------
def guest(d: Path) -> int:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    hb = [PY, "-m", "hybridiag"]
    rc = subprocess.run(hb + ["hil", "--interface", "socketcan", "--channel", "vcan0", "--cycle",
                              str(d / "cycle.csv"), "--system", SYSTEM, "--fault", FAULT, "--seed", "3",
                              "--realtime", "0", "--log", str(d / "hil.log"),
                              "--out", str(d / "hil.parquet")],
                        env=env).returncode
    (d / "hil.rc").write_text(str(rc))
    ecu = subprocess.Popen(hb + ["ecu", "--system", SYSTEM, "--interface", "socketcan", "--channel", "vcan0",
                                 "--log", str(d / "ecu.log"), "--out", str(d / "ecu.parquet"),
                                 "--idle-stop", "3"], env=env, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:  # imports take seconds in the emulated guest
        line = ecu.stderr.readline()
        print(line, end="")
        if not line or "listening" in line:
            break
    play = subprocess.run(["canplayer", "-I", str(d / "plant.log"), "vcan0=can0"]).returncode
    (d / "play.rc").write_text(str(play))
    try:
        print(ecu.communicate(timeout=120)[1])
    except subprocess.TimeoutExpired:
        ecu.terminate()  # SIGTERM: the node flushes and writes
        ecu.wait(timeout=30)
    (d / "ecu.rc").write_text(str(ecu.returncode))
    return 0


# ---- host side ----------------------------------------------------------------------------
def _vcan_run():
    have_vcan = Path("/sys/class/net/vcan0").exists()
    tool = _vm_tool()
    if not have_vcan and tool is None:
        pytest.skip("no vcan0 here and no vcan-vm tool (../shared/tools/vcan-vm or tools/vcan_vm)")
    if shutil.which("canplayer") is None:
        if os.geteuid() == 0 and shutil.which("apt-get"):
            subprocess.run(["apt-get", "install", "-y", "-qq", "can-utils"], capture_output=True)
        if shutil.which("canplayer") is None:
            pytest.skip("can-utils (canplayer) is not installed and could not be installed")
    d = ROOT / "out" / f"vcan-test-{os.getpid()}"   # under the guest's writable $PWD; out/ is ignored
    d.mkdir(parents=True, exist_ok=True)
    try:
        _cycle_csv(d / "cycle.csv")
        _plant_log(d)
        cmd = [PY, str(Path(__file__).resolve()), "guest", str(d)]
        if not have_vcan:
            cmd = [str(tool), "--timeout", "500", "--", *cmd]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=560)
        files = {f.name: f.read_bytes() for f in d.iterdir()}
        if "hil.rc" not in files:  # the tool is here, so a guest that never reported is a failure
            why = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
            pytest.fail(f"the vcan guest did not run the scenarios: {why}\n{p.stdout[-2000:]}")
        print(p.stdout[-2000:], p.stderr[-500:])
        return d, files, p
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_socketcan_scenarios_on_vcan0(tmp_path):
    # one test, so that pytest-xdist boots the guest once, not once per worker
    # hil exits 0 only when every plant frame reached the ECU, message by message. (The
    # "1 ETC2 lost" seen before, about 1 run in 5, was the sampler's count of a window
    # without ETC2 when wall-time stamps split a burst, not a lost frame: see
    # HilResult.nothing_lost and tests/test_can_sampler.py.)
    run = _vcan_run()
    check_hil_over_vcan0_in_two_processes_isolates_and_equals_its_replay(run, tmp_path)
    check_canplayer_log_into_the_ecu_gives_the_same_dm1(run, tmp_path)


def _verdicts_of_log(data: bytes, tmp: Path):
    import pandas as pd

    from hybridiag import Diagnoser
    from hybridiag.can.sampler import Sampler
    from hybridiag.formats.registry import read_all

    (tmp / "x.log").write_bytes(data)
    frames = read_all(tmp / "x.log")
    s = Sampler()
    smp = pd.concat([s.feed(frames), s.flush()], ignore_index=True)
    return frames, Diagnoser(SYSTEM).run(smp)


def _parquet(data: bytes, tmp: Path):
    import pandas as pd

    (tmp / "x.parquet").write_bytes(data)
    return pd.read_parquet(tmp / "x.parquet")


def check_hil_over_vcan0_in_two_processes_isolates_and_equals_its_replay(vcan_run, tmp_path):
    import pandas as pd

    from hybridiag.can import dm1

    d, files, p = vcan_run
    assert files.get("hil.rc") == b"0", p.stdout[-3000:]
    live = _parquet(files["hil.parquet"], tmp_path)
    frames, replayed = _verdicts_of_log(files["hil.log"], tmp_path)
    assert len(live) > CYCLE_S * 80 * 0.95
    # a results file holds r/T/Tn as float32, which is exact for the float core's values
    replayed = replayed.astype(live.dtypes.to_dict())
    # The node closes its last window when the bus goes quiet; the replay of its record
    # closes it at the end of the file. Whether that window held a whole burst depends on
    # where the guest's wall-clock stamps fell, so the two may differ by that one last
    # sample (seen: 962 against 961); every sample before it must be equal.
    n = min(len(live), len(replayed))
    assert abs(len(live) - len(replayed)) <= 1, (len(live), len(replayed))
    pd.testing.assert_frame_equal(live.iloc[:n].reset_index(drop=True),
                                  replayed.iloc[:n].reset_index(drop=True))
    assert live[f"dtc_{SYSTEM}"].iloc[-1] == "f_em_U_sens"
    tl = dm1.dm1_timeline(frames)
    assert tl and tl[-1].faults == ("f_em_U_sens",)


def check_canplayer_log_into_the_ecu_gives_the_same_dm1(vcan_run, tmp_path):

    from hybridiag.can import dm1
    from hybridiag.nodes.ecu import EcuNode

    d, files, p = vcan_run
    assert files.get("play.rc") == b"0" and files.get("ecu.rc") == b"0", p.stdout[-3000:]
    frames, replayed = _verdicts_of_log(files["ecu.log"], tmp_path)
    live = _parquet(files["ecu.parquet"], tmp_path)
    assert len(live) == len(replayed)
    assert (live[f"dtc_{SYSTEM}"].to_numpy() == replayed[f"dtc_{SYSTEM}"].to_numpy()).all()
    got = [x.faults for x in dm1.dm1_timeline(frames)]
    node = EcuNode(SYSTEM)
    sent = np.concatenate([node.handle(_plant_frames(files, tmp_path)), node.flush()])
    want = [x.faults for x in dm1.dm1_timeline(sent)]

    def changes(seq):
        return [s for i, s in enumerate(seq) if i == 0 or s != seq[i - 1]]

    assert changes(got) == changes(want) == [(), ("f_em_U_sens",)]


def _plant_frames(files, tmp):
    from hybridiag.formats.registry import read_all

    (tmp / "p.log").write_bytes(files["plant.log"])
    return read_all(tmp / "p.log")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "guest":
        sys.exit(guest(Path(sys.argv[2])))
    print("usage: test_can_vcan.py guest DIR", file=sys.stderr)
    sys.exit(2)
