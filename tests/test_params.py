"""The parameter source: every number has a unit and an origin."""

import pytest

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


def test_toml_cache_gives_what_tomllib_gives(tmp_path, monkeypatch):
    """params.toml_loads: tomllib's document, from a JSON copy keyed by the bytes' SHA-256
    once parsed (a damaged copy is parsed again, HYBRIDIAG_CACHE=off keeps none); a
    malformed file raises as tomllib does; a document JSON cannot give back (a date) is
    not cached."""
    import tomllib

    from hybridiag.params import PARAMS_FILE, toml_loads

    monkeypatch.setenv("HYBRIDIAG_CACHE", str(tmp_path / "c"))
    data = PARAMS_FILE.read_bytes()
    want = tomllib.loads(data.decode())
    assert toml_loads(data) == want
    files = list((tmp_path / "c" / "toml").glob("*.json"))
    assert len(files) == 1
    assert toml_loads(data) == want  # from the copy
    files[0].write_text("{not json")
    assert toml_loads(data) == want
    dated = b"when = 2026-12-16T10:00:00Z\n"
    assert toml_loads(dated) == tomllib.loads(dated.decode())
    assert len(list((tmp_path / "c" / "toml").glob("*.json"))) == 1
    with pytest.raises(tomllib.TOMLDecodeError):
        toml_loads(b"a = = 1\n")
    monkeypatch.setenv("HYBRIDIAG_CACHE", "off")
    assert toml_loads(b"x = 1.5\n") == {"x": 1.5}
    assert len(list((tmp_path / "c" / "toml").glob("*.json"))) == 1
