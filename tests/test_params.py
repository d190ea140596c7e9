"""The parameter source: every number has a unit and an origin."""

from hybridiag import params


def _entries(node, where=""):
    for k, v in node.items():
        if isinstance(v, dict) and ("value" in v or "nu" in v):
            yield f"{where}.{k}", v
        elif isinstance(v, dict):
            yield from _entries(v, f"{where}.{k}")
        else:
            raise AssertionError(f"{where}.{k} is a bare value, not {{value, unit, origin}}")


def test_every_parameter_has_unit_and_origin():
    raw = params.load_raw()
    n = 0
    for name, e in _entries(raw):
        n += 1
        assert isinstance(e.get("unit"), str) and e["unit"], name
        assert isinstance(e.get("origin"), str) and len(e["origin"]) >= 4, name
    assert n > 80


def test_tables_have_matching_lengths():
    p = params.load()
    assert len(p["gearbox"]["ratios"]) == 12
    assert len(p["driver"]["gear_up_speed"]) == len(p["driver"]["gear_down_speed"]) == 12
    assert len(p["battery"]["U_oc"]) == len(p["battery"]["U_oc_soc"])
    assert len(p["engine"]["T_max"]) == len(p["engine"]["T_max_w"])
    r = p["gearbox"]["ratios"]
    assert all(a > b for a, b in zip(r, r[1:]))
