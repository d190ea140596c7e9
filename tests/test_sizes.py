"""Fault size estimates (docs/sizes.md): the estimators of the declarations, their
accuracy on noise-free drives, the CAN signals the node sends (the bus equals the offline
run within the signal's scaling), the results MCAP field under Foxglove's rules."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hybridiag.sim import Fault, simulate

from hybridiag import Diagnoser, systems
from hybridiag.can.codec import Codec
from hybridiag.can.sampler import Sampler
from hybridiag.errors import InputError
from hybridiag.nodes.ecu import EcuNode
from hybridiag.nodes.plant import simulate_frames
from hybridiag.signals import FAULT_UNITS

ONSET = 60.0
# noise-free drives, Table 4.1 sizes: the residual is exactly r = s f (or its ratio or
# quadratic form), so each estimate must be within 0.1 % of the true size (measured: at
# most 0.01 %, DS3 f_pe; every other one below 0.001 %).
TOL_DEFAULT = 0.1
TOL: dict = {}


def test_every_declared_estimator_is_compiled():
    for s in systems.all_specs():
        assert Diagnoser(s.name).sizes == [z.fault for z in s.sizes]
    assert Diagnoser("ds4").sizes == ["f_em_R", "f_pe", "f_em_k"]  # FAULTS order


@pytest.mark.parametrize("bad,match", [
    ('f_em_ka = { test = "t1", form = "linear" }', "does not react"),
    ('f_em_k = { test = "t1", form = "linear" }', "not a fault of the system"),
    ('f_pe = { test = "t9", form = "linear" }', "test must be one of"),
    ('f_pe = { test = "t1", form = "cubic" }', "form must be one of"),
    ('f_pe = { test = "t1", form = "linear", regressor = "hd_ds2_s_em_R" }', "regressor must name"),
    ('f_em_U_sens = { test = "t1", form = "offset" }', "s = 1 or s = -1 goes with"),
    ('f_em_U_sens = { test = "t1", form = "offset", s = 2 }', "s = 1 or s = -1 goes with"),
    ('f_em_U_sens = { test = "t1", form = "offset", s = 1.0 }', "s = 1 or s = -1 goes with"),
    ('f_em_U_sens = { test = "t1", form = "linear", s = 1 }', "s = 1 or s = -1 goes with"),
    ('f_em_U_sens = { test = "t1", form = "offset", s = 1, regressor = "hd_ds2_s_em_U_sens" }',
     "an offset estimate has no regressor"),
])
def test_bad_size_declarations_are_one_line_errors(tmp_path, bad, match):
    text = systems.spec("ds1").path.read_text().split("\n[sizes]\n")[0] + "\n[sizes]\n" + bad + "\n"
    p = tmp_path / "ds1.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        systems.load_file(p)


def _copy_systems(tmp_path):
    for f in systems.default_dir().glob("*.toml"):
        (tmp_path / f.name).write_text(f.read_text())
    return tmp_path


def test_a_named_regressor_is_another_systems_of_the_same_form(tmp_path):
    """ds2i's Tests 1-2 are DS2's: its [sizes] name DS2's regressors, so the generated
    registry calls those and declares no ds2i regressor (no forwarding functions)."""
    ds2i = systems.spec("ds2i")
    assert all(z.regressor == f"hd_ds2_s_{z.fault[2:]}" and not z.own
               for z in ds2i.sizes if z.form != "offset")
    registry = (systems.default_dir().parents[2] / "csrc" / "hd_registry.h").read_text()
    assert "hd_ds2i_s_" not in registry and "bool hd_ds2_s_em_R(" in registry
    d = _copy_systems(tmp_path)
    p = d / "ds2i.toml"
    p.write_text(p.read_text().replace('regressor = "hd_ds2_s_b_sc"', 'regressor = "hd_ds9_s_b_sc"'))
    with pytest.raises(InputError, match="no system defines a ratio regressor hd_ds9_s_b_sc"):
        systems.load_dir(d)
    p.write_text(ds2i.path.read_text().replace('form = "ratio", regressor = "hd_ds2_s_b_sc"',
                                               'form = "linear", regressor = "hd_ds2_s_b_sc"'))
    with pytest.raises(InputError, match="no system defines a linear regressor hd_ds2_s_b_sc"):
        systems.load_dir(d)


def test_offset_estimators_share_two_generated_regressors():
    """A sensor offset enters its test's residual as it is (r = +-f): the declarations say
    form = "offset", s = +-1, and the generated registry defines the two constant
    regressors once, for every system, instead of one hand-written function each."""
    root = systems.default_dir().parents[2] / "csrc"
    registry_c = (root / "hd_registry.c").read_text()
    offsets = [(s.name, z) for s in systems.all_specs() for z in s.sizes if z.form == "offset"]
    assert {(n, z.fault, z.s) for n, z in offsets} == {
        ("ds1", "f_em_U_sens", 1), ("ds2", "f_em_U_sens", -1), ("ds2i", "f_em_U_sens", -1),
        ("ds3", "f_b_U_sens_a", 1), ("ds3", "f_b_U_sens_b", -1)}
    for fn in ("hd_offset_plus", "hd_offset_minus"):
        assert registry_c.count(f"static bool {fn}(") == 1
    assert registry_c.count("hd_offset_plus}") == 2 and registry_c.count("hd_offset_minus}") == 3
    for f in ("hd_ds1.c", "hd_ds2.c", "hd_ds3.c", "hd_registry.h"):
        assert "U_sens" not in " ".join(ln for ln in (root / f).read_text().splitlines()
                                        if ln.startswith("bool "))


def test_sizes_need_their_pgn(tmp_path):
    p = tmp_path / "ds1.toml"
    p.write_text(systems.spec("ds1").path.read_text().replace("size_pgn = 0xFF60", ""))
    with pytest.raises(InputError, match="needs size_pgn"):
        systems.load_file(p)


def _noise_free(fault: str) -> pd.DataFrame:
    from hybridiag import params

    size = float(params.load()["faults"]["size"][fault])
    return simulate("ftp75", faults=[Fault(fault, size, ONSET)], seed=0, noise=False, duration=240.0), size


@pytest.mark.parametrize("fault", ["f_em_ka", "f_em_R", "f_pe", "f_b_sc", "f_em_U_sens", "f_b_U_sens_a",
                                   "f_b_U_sens_b", "f_gb_w_sens"])
def test_estimates_of_the_chapter_4_faults_noise_free(fault):
    df, size = _noise_free(fault)
    checked = 0
    for s in ("ds1", "ds2", "ds3", "ds2i"):
        d = Diagnoser(s)
        if fault not in d.sizes:
            continue
        v = d.run(df)
        est = v[f"size_{s}_{fault}"].to_numpy()
        t = v["t"].to_numpy()
        assert not np.isfinite(est[t < ONSET]).any(), f"{s}: a size before the onset"
        ok = np.flatnonzero(np.isfinite(est))
        assert ok.size, f"{s}: no estimate of {fault}"
        err = 100.0 * abs(est[ok[-1]] - size) / abs(size)
        assert err < TOL.get((s, fault), TOL_DEFAULT), f"{s} {fault}: {est[ok[-1]]} vs {size} ({err:.2f} %)"
        # a size only while the diagnosis names the fault or has confirmed it
        named = v[f"diag_{s}"].str.split("|").map(lambda x, f=fault: f in x) | \
            v[f"dtc_{s}"].str.split("|").map(lambda x, f=fault: f in x)
        assert named.to_numpy()[ok].all()
        checked += 1
    assert checked


def test_fault_free_drive_has_no_size_and_dm11_clears_it():
    df = simulate("ftp75", seed=0, noise=True, duration=120.0)
    for s in ("ds1", "ds3"):
        v = Diagnoser(s).run(df)
        assert v[[c for c in v if c.startswith("size_")]].isna().all().all()
    df, size = _noise_free("f_pe")
    d = Diagnoser("ds1")
    v = d.run(df)
    assert v["dtc_ds1"].iloc[-1] == "f_pe" and math.isfinite(v["size_ds1_f_pe"].iloc[-1])
    d.reset()  # keeps the DTC and its size
    assert math.isfinite(d.step(df.iloc[-1].to_dict())["size_ds1_f_pe"])
    d.clear_dtc()  # DM11: the DTC and its size go
    assert not math.isfinite(d.step(df.iloc[-1].to_dict())["size_ds1_f_pe"])


def _bus_sizes(codec: Codec, sent: np.ndarray, system: str) -> dict[str, np.ndarray]:
    dec = codec.decode(sent)
    out = {}
    for k, m in enumerate(codec.messages):
        if m.name.startswith(f"HD_{system.upper()}_S"):
            for name, x in dec.values[k].items():
                out[name] = x
    return out


@pytest.mark.parametrize("system,machine,fault", [("ds4", "map", "f_em_k=-0.03@40"),
                                                  ("ds1", "dc", "f_em_R=-0.5@40")])
def test_node_sends_the_sizes_of_the_offline_run(system, machine, fault):
    codec = Codec.default()
    df, frames = simulate_frames("ftp75", faults=[fault], seed=3, duration=120.0, machine=machine)
    node = EcuNode(system, codec=codec)
    sent = np.concatenate([node.handle(frames.reshape(-1)), node.flush()])
    s = Sampler(codec)
    table = pd.concat([s.feed(frames.reshape(-1)), s.flush()], ignore_index=True)
    off = Diagnoser(system).run(table)
    mine = node.verdict_table()
    bus = _bus_sizes(codec, sent, system)
    assert sorted(bus) == sorted(f"size_{system}_{f}" for f in Diagnoser(system).sizes)
    scale = {sig.name: sig.scale for m in codec.messages for sig in m.signals}
    n = len(off)
    assert len(mine) == n
    confirmed = fault.split("=")[0]
    for col, x in bus.items():
        o = off[col].to_numpy()
        np.testing.assert_array_equal(mine[col].to_numpy(), o)  # the node's own record
        assert len(x) == n
        np.testing.assert_array_equal(np.isfinite(x), np.isfinite(o))  # NA exactly where no estimate
        both = np.isfinite(o)
        assert np.abs(x[both] - o[both]).max(initial=0.0) <= scale[col] / 2 + 1e-12
    got = bus[f"size_{system}_{confirmed}"]
    assert np.isfinite(got[-1])


def test_units_and_results_mcap_field_load_by_foxglove_rules(tmp_path):
    from mcap.reader import make_reader
    from test_foxglove import _check_mcap, foxglove_fields

    from hybridiag.formats.results import units_of, write_results

    df, size = _noise_free("f_b_U_sens_a")
    v = Diagnoser("ds3").run(df)
    path = tmp_path / "res.mcap"
    write_results(v, str(path), ["ds3"], meta={"command": "test"})
    assert _check_mcap(path)["/diag/ds3"] == len(v)
    units = units_of(v.columns)
    assert units["size_ds3_f_b_U_sens_a"] == FAULT_UNITS["f_b_U_sens_a"] == "V"
    assert units["size_ds3_f_em_R"] == "- (relative)"
    got = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for chan in summary.channels.values():
            if chan.topic == "/diag/ds3":
                schema = json.loads(summary.schemas[chan.schema_id].data)
                assert foxglove_fields(schema)["size_ds3_f_b_U_sens_a"] == "number"
        for _, _ch, msg in reader.iter_messages(topics=["/diag/ds3"]):
            got.append(json.loads(msg.data).get("size_ds3_f_b_U_sens_a", math.nan))
    got = np.array(got)
    want = v["size_ds3_f_b_U_sens_a"].to_numpy()
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))  # absent = no estimate
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-12)
    assert abs(got[-1] - size) / size < 0.02
