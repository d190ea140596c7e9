"""Bus options merged exactly as python-can merges them: arguments over the environment
(CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE, CAN_CONFIG) over its config file, key by key.

Each case is checked against ``can.util.load_config`` itself, not against a copy of its
rules; a config file is written to a temporary HOME (``~/can.conf``)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import can
import pytest

from hybridiag.can.bus import open_bus, resolve_config
from hybridiag.nodes.options import add_bus_arguments, bus_config

pytestmark = pytest.mark.skipif(os.path.exists("/etc/can.conf"),
                                reason="/etc/can.conf on this machine would join every case")

ENV_KEYS = ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG")


@pytest.fixture
def clean(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    for k in ENV_KEYS:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setattr(can, "rc", {})
    return tmp_path


def _setup(home, monkeypatch, env: dict, conf: dict):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    if conf:
        (home / "can.conf").write_text("[default]\n" + "".join(f"{k} = {v}\n" for k, v in conf.items()))


def _args(argv):
    p = argparse.ArgumentParser()
    add_bus_arguments(p)
    return bus_config(p.parse_args(argv))


# (name, command-line arguments, environment, config file)
CASES = [
    ("arg alone", ["-i", "virtual", "-c", "a", "--bitrate", "250000"], {}, {}),
    ("env alone", [], {"CAN_INTERFACE": "virtual", "CAN_CHANNEL": "b", "CAN_BITRATE": "125000"}, {}),
    ("config alone", [], {}, {"interface": "virtual", "channel": "c", "bitrate": "500000"}),
    ("env json", [], {"CAN_CONFIG": '{"interface": "virtual", "channel": "j", "rx_queue_size": 8}'},
     {}),
    ("config interface, arg channel", ["-c", "vcan1"], {}, {"interface": "socketcan"}),
    ("env interface, arg channel", ["-c", "vcan1"], {"CAN_INTERFACE": "socketcan"}, {}),
    ("arg interface, env channel", ["-i", "virtual"], {"CAN_CHANNEL": "e"}, {"channel": "f"}),
    ("env interface, config channel, arg bitrate", ["--bitrate", "1000000"],
     {"CAN_INTERFACE": "virtual"}, {"channel": "g", "bitrate": "250000"}),
    ("all three set the channel", ["-c", "arg"], {"CAN_INTERFACE": "virtual", "CAN_CHANNEL": "env"},
     {"channel": "conf"}),
    ("env over config", [], {"CAN_CHANNEL": "env"}, {"interface": "virtual", "channel": "conf"}),
    ("bus-kwarg and fd", ["-i", "virtual", "-c", "k", "--fd", "--bus-kwarg", "receive_own_messages=true",
                          "--bus-kwarg", "rx_queue_size=64"], {}, {"data_bitrate": "2000000"}),
]


@pytest.mark.parametrize("name,argv,env,conf", CASES, ids=[c[0] for c in CASES])
def test_merge_is_python_cans(clean, monkeypatch, name, argv, env, conf):
    _setup(clean, monkeypatch, env, conf)
    given = _args(argv)
    cfg, defaulted = resolve_config(given)
    assert not defaulted
    assert cfg == dict(can.util.load_config(config=given))
    if cfg["interface"] == "virtual":
        bus = open_bus(**given)
        try:
            assert bus.channel_info == f"Virtual bus channel {cfg['channel']}"
        finally:
            bus.shutdown()
    else:  # no CAN in this kernel: the error names the bus python-can chose
        with pytest.raises(Exception, match=f"{cfg['interface']}:{cfg['channel']}"):
            open_bus(**given).shutdown()


def test_nothing_configured_is_the_virtual_bus(clean):
    cfg, defaulted = resolve_config({})
    assert defaulted and cfg["interface"] == "virtual"
    bus = open_bus()
    try:
        assert type(bus).__name__ == "VirtualBus"
    finally:
        bus.shutdown()


def test_bus_kwarg_needs_key_value(clean):
    from hybridiag.errors import InputError

    with pytest.raises(InputError, match="KEY=VALUE"):
        _args(["--bus-kwarg", "novalue"])
    with pytest.raises(InputError, match="bitrate"):
        _args(["--bitrate", "0"])


def _env(home, **extra):
    env = {k: v for k, v in os.environ.items() if k not in ENV_KEYS}
    env.update(HOME=str(home), **extra)
    return env


def test_ecu_config_socketcan_and_channel_is_socketcan(clean):
    """~/can.conf says socketcan, only --channel is given: python-can opens socketcan:vcan1,
    so must ecu (it used to open a virtual bus named vcan1 and wait forever)."""
    (clean / "can.conf").write_text("[default]\ninterface = socketcan\n")
    p = subprocess.run([sys.executable, "-m", "hybridiag", "ecu", "--system", "ds1", "--channel", "vcan1",
                        "--idle-stop", "0.1"], env=_env(clean), capture_output=True, text=True, timeout=60)
    if p.returncode == 0:  # pragma: no cover - a kernel with vcan1
        pytest.skip("this machine has a vcan1")
    assert "socketcan:vcan1" in p.stderr and "Traceback" not in p.stderr


def test_node_alone_on_the_virtual_bus_is_warned(clean):
    p = subprocess.run([sys.executable, "-m", "hybridiag", "plant", "--duration", "1", "--window", "0"],
                       env=_env(clean), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "warning: plant is on the in-process virtual bus" in p.stderr
    p = subprocess.run([sys.executable, "-m", "hybridiag", "plant", "--duration", "1", "--window", "0",
                        "-i", "virtual", "-c", "x"], env=_env(clean), capture_output=True, text=True,
                       timeout=120)
    assert "warning" in p.stderr  # given explicitly, still alone in its process


def test_ecu_alone_on_the_virtual_bus_is_warned(clean):
    import signal

    p = subprocess.Popen([sys.executable, "-m", "hybridiag", "ecu", "--system", "ds1"], env=_env(clean),
                         stderr=subprocess.PIPE, text=True)
    try:
        first, second = p.stderr.readline(), p.stderr.readline()
    finally:
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=30)
    assert "listening" in first
    assert "warning: ecu is on the in-process virtual bus" in second
