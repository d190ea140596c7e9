"""The C real-time node (csrc/hd_node.c through hybridiag.can.node / EcuNode) against the
Python node it replaced (tests/ecu_reference.py): the same frames out, bit for bit, and
the same verdicts; DM1 by BAM and DM11 in between; and a node that falls behind counts
it and makes its tests invalid instead of alarming."""

from __future__ import annotations

import numpy as np
import pytest
from ecu_reference import ReferenceEcuNode

from hybridiag.can import dm1, j1939
from hybridiag.can.codec import Codec
from hybridiag.nodes.ecu import EcuNode
from hybridiag.nodes.plant import simulate_frames


def _frames(duration, faults=(), seed=5):
    _, f = simulate_frames("ftp75", list(faults), seed=seed, duration=duration)
    return f.reshape(-1)


def _both(system, stream, chunk=997, poke=None):
    a, b = ReferenceEcuNode(system), EcuNode(system)
    oa, ob = [], []
    for i in range(0, len(stream), chunk):
        if poke is not None:
            poke(i, a, b)
        oa.append(a.handle(stream[i:i + chunk]))
        ob.append(b.handle(stream[i:i + chunk]))
    oa.append(a.flush())
    ob.append(b.flush())
    return a, b, np.concatenate(oa), np.concatenate(ob)


@pytest.mark.parametrize("system,fault", [("ds1", "f_em_R=-0.5@10"), ("ds2", "f_b_sc=-0.3@10"),
                                          ("ds3", "f_em_U_sens=0.1@10")])
def test_c_node_sends_what_the_python_node_sent(system, fault):
    a, b, oa, ob = _both(system, _frames(40.0, [fault]))
    assert len(oa) == len(ob) and (oa == ob).all()
    va, vb = a.verdict_table(), b.verdict_table()
    assert va.equals(vb)
    assert b.stats.samples == len(vb) == a.stats.samples
    assert b.stats.overruns == 0 and b.stats.gap_steps == 0


def test_dm1_by_bam_and_dm11_as_the_python_node():
    stream = _frames(30.0)
    c = Codec.default()
    rq = c.by_name["RQST"]
    req = c.frames_of(rq, c.pack(rq, {"RQST_PGN": np.array([j1939.PGN_DM11])}, n=1), np.array([21.0001]))
    stream = np.concatenate([stream, req])
    stream = stream[np.argsort(stream["t"], kind="stable")]

    def poke(i, a, b):  # two confirmed faults from 5 s on: the DM1 needs BAM
        if stream["t"][i] > 5.0 and not getattr(poke, "done", False):
            poke.done = True
            a.diag._st.dtc = 0b11
            b.core._nd.diag.dtc = 0b11

    a, b, oa, ob = _both("ds2", stream, poke=poke)
    assert len(oa) == len(ob) and (oa == ob).all()
    tl = dm1.dm1_timeline(ob)
    assert any(d.faults == ("f_em_ka", "f_em_R") for d in tl)
    assert tl[-1].faults == ()
    assert b.stats.dm11_received == 1 and b.stats.dm1_sent == a.stats.dm1_sent


def test_a_node_that_falls_behind_counts_it_and_does_not_alarm():
    # the receive task gets 3 s of frames before the 12.5 ms task runs once: the queue
    # (HD_NODE_QUEUE samples) overflows; what it could not take is counted, not computed
    stream = _frames(50.0, ["f_em_R=-0.5@100"])
    n = EcuNode("ds1")
    cut = np.searchsorted(stream["t"], [40.0, 43.0])
    n.handle(stream[:cut[0]])
    n.core.rx(stream[cut[0]:cut[1]])
    assert n.core.pending == n.core._lib.HD_NODE_QUEUE
    tx, v = n.core.task(now=float(stream["t"][cut[1] - 1]))
    n._publish(tx, v)
    n.handle(stream[cut[1]:])
    st = n.stats
    assert st.overruns == 240 - n.core._lib.HD_NODE_QUEUE
    assert st.gap_steps == 1
    t = n.verdict_table()
    assert len(t) + st.overruns == len(stream) // len(Codec.default().plant_messages())
    assert not t.filter(like="alarm_").to_numpy().any()
    assert not t.filter(like="Tn_").isna().any().any()


def test_late_verdicts_are_counted_on_the_given_clock():
    stream = _frames(2.0)
    n = EcuNode("ds3")
    n.handle(stream, now=float(stream["t"][-1]))   # all of it arrives at once, 2 s late
    assert 0 < n.stats.late_verdicts < n.stats.samples
    m = EcuNode("ds3")
    m.handle(stream)                                # bus time: never late
    assert m.stats.late_verdicts == 0


def test_a_silence_of_every_input_restarts_the_tests():
    stream = _frames(10.0)
    gap = (stream["t"] > 4.0) & (stream["t"] < 5.0)
    n = EcuNode("ds1")
    n.handle(stream[~gap])
    n.flush()
    assert n.sampler.stats.restarts == 1 and n.stats.gap_steps == 1
