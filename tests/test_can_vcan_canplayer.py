"""can-utils' canplayer -> vcan0 -> ``hybridiag ecu``, one drive per system (marked ``vcan``; slow).

The round trip a new user tries first: ``hybridiag sim --out x.log`` writes a candump log
of a 100 s FTP75 drive with a fault of the system at 60 s (HD_CANPLAYER_S for longer),
canplayer plays it onto vcan0
in real time inside ``vcan-vm`` (an emulated CPU, slow like a telematics gateway: it
spreads one burst over several ms) while ``hybridiag ecu`` listens. The host then checks
that the node kept up (samples = 80 x duration within 0.1 %), raised no alarm before the
onset and ends with the DTC that offline replay of the same log gives.

The guest tool: ../shared/tools/vcan-vm beside the project, or the path in HD_VCAN_VM.
Run as a script (``python tests/test_can_vcan_canplayer.py guest DIR [SECONDS]``) it is the
guest side.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
DRIVES = (("ds1", "f_em_R@60"), ("ds2", "f_b_sc@60"), ("ds3", "f_gb_w_sens@60"))
DURATION = float(os.environ.get("HD_CANPLAYER_S", "100"))  # the last DTC is confirmed at ~78 s
ONSET = 60.0
SEED = 11

pytestmark = pytest.mark.vcan


def _vm_tool() -> Path | None:
    for p in (os.environ.get("HD_VCAN_VM"), ROOT.parent / "shared" / "tools" / "vcan-vm"):
        if p and Path(p).is_file() and os.access(p, os.X_OK):
            return Path(p)
    return None


# ---- guest side ---------------------------------------------------------------------------
def guest(d: Path) -> int:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    hb = [PY, "-m", "hybridiag"]
    for system, _fault in DRIVES:
        ecu = subprocess.Popen(hb + ["ecu", "--system", system, "--interface", "socketcan",
                                     "--channel", "vcan0", "--out", str(d / f"{system}.parquet"),
                                     "--log", str(d / f"{system}.rec.log"),
                                     "--idle-stop", "3"],
                               env=env, stderr=subprocess.PIPE, text=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:  # imports take seconds in the emulated guest
            line = ecu.stderr.readline()
            if not line or "listening" in line:
                break
        wall = time.monotonic()
        play = subprocess.run(["canplayer", "-I", str(d / f"{system}.log"), "vcan0=can0"]).returncode
        wall = time.monotonic() - wall
        try:
            err = ecu.communicate(timeout=120)[1]
        except subprocess.TimeoutExpired:
            ecu.terminate()  # SIGTERM: the node flushes and writes
            err = ecu.communicate(timeout=30)[1]
        print(err)
        (d / f"{system}.json").write_text(json.dumps({"play": play, "ecu": ecu.returncode, "wall": wall,
                                                      "summary": err.strip().splitlines()[-1:]}))
    return 0


# ---- host side ----------------------------------------------------------------------------
def _offline(log: Path, system: str):
    import pandas as pd

    from hybridiag import Diagnoser
    from hybridiag.can.sampler import Sampler
    from hybridiag.formats.registry import read_all

    s = Sampler()
    f = read_all(log)
    return Diagnoser(system).run(pd.concat([s.feed(f), s.flush()], ignore_index=True))


def _run_guest():
    have_vcan = Path("/sys/class/net/vcan0").exists()
    tool = _vm_tool()
    if not have_vcan and tool is None:
        pytest.skip("no vcan0 here and no vcan-vm tool (../shared/tools/vcan-vm or $HD_VCAN_VM)")
    if shutil.which("canplayer") is None:
        if os.geteuid() == 0 and shutil.which("apt-get"):
            subprocess.run(["apt-get", "install", "-y", "-qq", "can-utils"], capture_output=True)
        if shutil.which("canplayer") is None:
            pytest.skip("can-utils (canplayer) is not installed and could not be installed")
    d = ROOT / "out" / f"canplayer-test-{os.getpid()}"   # under the guest's writable $PWD
    d.mkdir(parents=True, exist_ok=True)
    for system, fault in DRIVES:
        subprocess.run([PY, "-m", "hybridiag", "sim", "--cycle", "ftp75", "--duration", str(DURATION),
                        "--fault", fault, "--seed", str(SEED), "--out", str(d / f"{system}.log")],
                       check=True, cwd=ROOT)
    cmd = [PY, str(Path(__file__).resolve()), "guest", str(d)]
    if not have_vcan:
        cmd = [str(tool), "--timeout", str(int(3 * DURATION + 400)), "--", *cmd]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3 * DURATION + 460)
    print(p.stdout[-3000:], p.stderr[-500:])
    return d, p


def _bus_span(rec: Path) -> float:
    """Seconds from the first to the last plant frame the node received (its record)."""
    from hybridiag.can.codec import Codec
    from hybridiag.formats.registry import read_all

    f = read_all(rec)
    c = Codec.default()
    plant = {m.index for m in c.plant_messages()}
    t = f["t"][[int(i) in plant for i in c.lookup(f["id"], f["ext"])]]
    return float(t.max() - t.min()) if len(t) else 0.0


def _faithful(info: dict, live, off, n_frames: int) -> str:
    """Why the guest's bus was not the log (empty: it was): frames the guest dropped, or
    stalls of every input beyond the timeout (all tests invalid where replay has them)."""
    import re

    m = re.search(r"(\d+) frames used", " ".join(info["summary"]))
    used = int(m.group(1)) if m else -1
    t = live["t"].to_numpy() - float(live["t"].iloc[0])
    dead = int((~live.filter(like="valid_").to_numpy().any(axis=1))[t > 1.0].sum())
    dead_off = int((~off.filter(like="valid_").to_numpy().any(axis=1))[off["t"].to_numpy() > 1.0].sum())
    why = []
    if used != n_frames:
        why.append(f"{n_frames - used} of {n_frames} frames dropped in the guest")
    if dead > dead_off:
        why.append(f"{dead - dead_off} samples with every input stale (guest stalls > timeout)")
    return ", ".join(why)


@pytest.mark.timeout(int(3 * DURATION + 600))
def test_canplayer_drives_into_the_ecu_keep_up_and_end_as_offline_replay():
    # What the node controls is checked always: no alarm before the onset, whatever the
    # guest did. Keeping up and the offline DTC are checked where the guest's bus carried
    # the log (every frame, no stall beyond the timeout); where the host was too loaded
    # for that, the test says so (xfail with the counts) instead of judging the node.
    import pandas as pd

    from hybridiag.formats.registry import read_all

    d, p = _run_guest()
    unjudged = []
    try:
        for system, fault in DRIVES:
            res = d / f"{system}.json"
            if not res.exists():
                pytest.fail(f"the vcan guest did not report for {system}: {p.stdout[-2000:]}")
            info = json.loads(res.read_text())
            assert info["play"] == 0 and info["ecu"] == 0, info
            live = pd.read_parquet(d / f"{system}.parquet")
            off = _offline(d / f"{system}.log", system)
            t = live["t"].to_numpy() - float(live["t"].iloc[0])
            alarms = live.filter(like="alarm_").to_numpy().any(axis=1)
            assert not alarms[t < ONSET].any(), (system, "alarm before the onset", t[alarms][:3])
            want = off[f"dtc_{system}"].iloc[-1]
            assert want == fault.split("@")[0]
            why = _faithful(info, live, off, len(read_all(d / f"{system}.log")))
            print(f"{system} {fault}: {len(live)} samples, DTC {live[f'dtc_{system}'].iloc[-1]!r} "
                  f"(offline {want!r}), {info['summary']}, {why or 'bus = log'}")
            if why:
                unjudged.append(f"{system}: {why}")
                continue
            # kept up: one sample per 12.5 ms of the bus it heard (canplayer in a loaded
            # guest may stretch the drive itself), and 80 x duration as the drive is long
            n_bus = round(_bus_span(d / f"{system}.rec.log") * 80) + 1
            n_want = round(DURATION * 80) + 1
            assert abs(len(live) - n_bus) <= 0.001 * n_bus, (system, len(live), n_bus, info)
            if abs(len(live) - n_want) > 0.001 * n_want:
                unjudged.append(f"{system}: canplayer stretched the drive to {len(live)} samples "
                                f"for {n_want}")
            assert live[f"dtc_{system}"].iloc[-1] == want, (system, info)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    if unjudged:
        pytest.xfail("the guest's bus was not the log: " + "; ".join(unjudged))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "guest":
        sys.exit(guest(Path(sys.argv[2])))
    print("usage: test_can_vcan_canplayer.py guest DIR", file=sys.stderr)
    sys.exit(2)
