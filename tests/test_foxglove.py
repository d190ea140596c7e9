"""Every MCAP the project writes, read by the rules of what nobody here wrote.

JSON channels: Foxglove Studio's and Lichtblick's reader of a ``jsonschema`` schema
(packages/mcap-support/src/parseJsonSchema.ts in foxglove/studio and
lichtblick-suite/lichtblick) turns the schema into message definitions and throws on
what it does not know. Its rules, as read from that file and written out here (not its
code): the root and every nested object has ``"type": "object"`` and ``properties``; a
field is either ``oneOf`` alternatives that all have a numeric ``const`` (an enum), or has
exactly one ``type`` string among boolean, string (``contentEncoding`` absent or
"base64"), number, integer, object (nested, same rules) and array (``items`` of type
boolean, string without contentEncoding, number, integer or object); anything else —
"null", a list of types, a missing type — is "Unsupported type". Messages are parsed
as strict JSON (no NaN, no Infinity) and each present value must match its field.

ROS 2 frames: decoded with mcap-ros2-support's own decoder (the dev extra).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hybridiag.cli import main

SCALARS = {"boolean", "string", "number", "integer"}


class Unsupported(ValueError):
    pass


def foxglove_fields(schema: dict, name: str = "root", path: str = "") -> dict:
    """{field path: kind} under Foxglove's parseJsonSchema rules; raises Unsupported."""
    if schema.get("type") != "object":
        raise Unsupported(f'Expected "type": "object" for schema {name}, got {schema.get("type")!r}')
    props = schema.get("properties")
    if not isinstance(props, dict):
        raise Unsupported(f"{name}: no properties")
    out = {}
    for field, fs in props.items():
        where = f"{path}{field}"
        if isinstance(fs.get("oneOf"), list):
            if not all(isinstance(a.get("const"), (int, float)) and not isinstance(a.get("const"), bool)
                       for a in fs["oneOf"]):
                raise Unsupported(f"{where}: oneOf alternatives must have number values")
            out[where] = "enum"
            continue
        t = fs.get("type")
        if not isinstance(t, str):
            raise Unsupported(f"Unsupported type {t!r} for {where}")
        if t == "string":
            if fs.get("contentEncoding") not in (None, "base64"):
                raise Unsupported(f"Unsupported contentEncoding for {where}")
            out[where] = "string"
        elif t in ("boolean", "number", "integer"):
            out[where] = t
        elif t == "object":
            out.update(foxglove_fields(fs, f"{name}.{field}", where + "."))
            out[where] = "object"
        elif t == "array":
            it = fs.get("items") or {}
            if it.get("type") == "object":
                foxglove_fields(it, f"{name}.{field}", where + ".")
            elif it.get("type") not in SCALARS or (it.get("type") == "string" and "contentEncoding" in it):
                raise Unsupported(f"Unsupported type {it.get('type')!r} for array item {where}")
            out[where] = "array"
        else:  # "null" and every other name
            raise Unsupported(f"Unsupported type {t!r} for {where}")
    return out


def _strict(data: bytes):
    def no_constant(c):
        raise ValueError(f"not strict JSON: {c}")

    return json.loads(data, parse_constant=no_constant)


def _matches(kind: str, v) -> bool:
    if kind == "boolean":
        return isinstance(v, bool)
    if kind in ("number", "enum"):
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if kind == "integer":
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == "string":
        return isinstance(v, str)
    return isinstance(v, dict) if kind == "object" else isinstance(v, list)


def test_the_rules_reject_what_foxglove_rejects():
    ok = {"type": "object", "properties": {"a": {"type": "number"}, "b": {"type": "boolean"}}}
    assert foxglove_fields(ok) == {"a": "number", "b": "boolean"}
    for bad in ({"type": ["number", "null"]}, {"type": "null"}, {}, {"oneOf": [{"const": "x"}]},
                {"type": "array", "items": {"type": "null"}}):
        with pytest.raises(Unsupported):
            foxglove_fields({"type": "object", "properties": {"a": bad}})


def _check_mcap(path) -> dict[str, int]:
    """Parse every jsonschema schema and every json message; returns messages per topic
    (every channel's topic, 0 when it has none)."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        fields = {}
        for cid, ch in summary.channels.items():
            counts[ch.topic] = 0
            sch = summary.schemas[ch.schema_id]
            if sch.encoding == "jsonschema":
                assert ch.message_encoding == "json"
                fields[cid] = foxglove_fields(_strict(sch.data), sch.name)
        seqs: dict[int, list[int]] = {}
        for _, ch, msg in reader.iter_messages():
            seqs.setdefault(ch.id, []).append(msg.sequence)
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            if ch.id not in fields:
                continue
            obj = _strict(msg.data)
            for k, v in obj.items():
                kind = fields[ch.id].get(k)
                assert kind is not None, f"{ch.topic}: field {k} not in its schema"
                assert _matches(kind, v), f"{ch.topic}.{k} = {v!r} is not {kind}"
                if kind == "object":
                    for k2, v2 in v.items():
                        assert _matches(fields[ch.id][f"{k}.{k2}"], v2)
        for cid, s in seqs.items():  # real sequence numbers: 0, 1, 2 ... per channel
            assert s == list(range(len(s))), summary.channels[cid].topic
    return counts


def _metadata(path) -> dict:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


@pytest.fixture(scope="module")
def faulty_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("fox")
    log = d / "drive.mcap"
    assert main(["sim", "--cycle", "ftp75", "--duration", "60", "--fault", "f_em_R=-0.5@20",
                 "--out", str(log)]) == 0
    return log


def test_replay_results_mcap_loads_in_foxglove(faulty_log, tmp_path):
    out = tmp_path / "r.mcap"
    assert main(["replay", str(faulty_log), "--system", "all", "--out", str(out), "-q"]) == 0
    counts = _check_mcap(out)
    assert {"/diag/ds1", "/diag/ds2", "/diag/ds3", "/signals", "/diag/log"} <= set(counts)
    assert counts["/diag/log"] > 0  # alarms and diagnoses of the fault
    meta = _metadata(out)["hybridiag"]
    from hybridiag.systems import systems_for

    assert meta["systems"] == ",".join(systems_for("dc")) and meta["source"].endswith("drive.mcap")
    assert len(meta["dbc_sha256"]) == 64 and meta["hybridiag_version"]
    units = json.loads(meta["units"])
    assert units["t"] == "s" and units["U_b_sens_a"] == "V"


@pytest.mark.parametrize("cmd", ["hil", "ecu"])
def test_node_results_mcap_same_topics_and_loads(faulty_log, tmp_path, cmd):
    out = tmp_path / f"{cmd}.mcap"
    if cmd == "hil":
        assert main(["hil", "--system", "ds2", "--duration", "30", "--out", str(out), "-q"]) == 0
    else:
        from hybridiag.can.bus import frames_to_messages, open_bus, send_all
        from hybridiag.formats.registry import read_all
        from hybridiag.nodes.ecu import EcuNode, EcuRunner

        msgs = frames_to_messages(read_all(faulty_log)[:20000])
        bus = open_bus("virtual", "fox-ecu")
        tx = open_bus("virtual", "fox-ecu")
        runner = EcuRunner(EcuNode("ds2"), bus, out_path=str(out), idle_stop=2.0)
        import threading

        th = threading.Thread(target=runner.run)
        th.start()
        send_all(tx, msgs)
        th.join(30)
        tx.shutdown()
        bus.shutdown()
        assert runner.error is None
    counts = _check_mcap(out)
    assert set(counts) == {"/diag/ds2", "/diag/log"} and counts["/diag/ds2"] > 100


def test_sim_signals_mcap_loads(tmp_path):
    from hybridiag.sim import simulate

    from hybridiag.formats.writers import write_log

    df = simulate("ftp75", seed=1, duration=10)
    df.loc[5, "w_gb_sens"] = np.nan  # a missing value: left out of that message
    out = tmp_path / "s.mcap"
    write_log(df, out, signals=True)
    assert _check_mcap(out)["/signals"] == len(df)


def test_no_missing_value_is_written(tmp_path):
    """A NaN is an absent field in that message, never null/NaN."""
    import pandas as pd

    from hybridiag.formats.results_mcap import McapOut

    df = pd.DataFrame({"t": [0.0, 0.1], "x": [np.nan, 1.5], "y": [np.inf, 2.0]})
    p = tmp_path / "n.mcap"
    with McapOut(p) as m:
        m.table("/n", df, title="n")
    from mcap.reader import make_reader

    with open(p, "rb") as f:
        msgs = [_strict(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert msgs == [{"t": 0.0}, {"t": 0.1, "x": 1.5, "y": 2.0}]


@pytest.mark.parametrize("cmd", ["sim", "hil"])
def test_ros2_frames_decode_with_mcap_ros2_support(tmp_path, cmd):
    pytest.importorskip("mcap_ros2", reason="mcap-ros2-support is in the dev extra")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from hybridiag.formats.registry import read_all

    out = tmp_path / "f.mcap"
    if cmd == "sim":
        argv = ["sim", "--cycle", "ftp75", "--duration", "5", "--out", str(out), "--frames", "ros2"]
    else:
        argv = ["hil", "--duration", "5", "--log", str(out), "--frames", "ros2", "-q"]
    assert main(argv) == 0
    ours = read_all(out)  # the project's reader of the same file
    got = []
    with open(out, "rb") as f:
        for schema, channel, _msg, ros in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages():
            assert schema.name == "can_msgs/msg/Frame" and channel.message_encoding == "cdr"
            got.append(ros)
    assert len(got) == len(ours) > 0
    for ros, row in zip(got[:500], ours[:500]):
        assert ros.id == row["id"] and ros.dlc == row["dlc"] and bool(ros.is_extended) == bool(row["ext"])
        assert bytes(ros.data) == row["data"].tobytes()
        t = ros.header.stamp.sec + ros.header.stamp.nanosec * 1e-9
        assert abs(t - row["t"]) < 1e-6


def test_shipped_layout_is_generated_and_opens_fields_that_exist(faulty_log, tmp_path):
    """The layout in the package is the generator's output, and every Plot path names a
    topic and field of a real results MCAP; the Log panel reads /diag/log."""
    from mcap.reader import make_reader

    from hybridiag import Diagnoser
    from hybridiag.formats import foxglove_layout as fl

    assert fl.shipped() == fl.text()
    lay = json.loads(fl.shipped())
    for s, n in fl.N_TESTS.items():
        assert len(Diagnoser(s).tests) == n
    out = tmp_path / "r.mcap"
    assert main(["replay", str(faulty_log), "--system", "all", "--out", str(out), "-q"]) == 0
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    fields = {ch.topic: set(json.loads(summary.schemas[ch.schema_id].data)["properties"])
              for ch in summary.channels.values()}
    plots = [c for k, c in lay["configById"].items() if k.startswith("Plot!")]
    assert len(plots) == 3
    for cfg in plots:
        for p in cfg["paths"]:
            topic, field = p["value"].rsplit(".", 1)
            assert field in fields[topic], p["value"]
    assert lay["configById"]["RosOut!diaglog"]["topicToRender"] in fields
    # every panel the mosaic shows is configured, and every configured one is shown
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(lay["layout"])) == sorted(lay["configById"])
