"""The module catalog: built-in types as conventions.md describes, user files validated."""

import json

import numpy as np
import pytest

from designer.core import (
    CatalogError,
    builtin_catalog,
    load_catalog_file,
    parse_module_type,
)
from designer.geometry._se3 import twist_from_point

L, W = 0.12, 0.05
H_E0 = np.array([[0, 0, 1, L / 2], [0, -1, 0, 0], [1, 0, 0, L / 2], [0, 0, 0, 1]])


def test_builtin_types():
    cat = builtin_catalog()
    assert {"robmat", "robmat_seed", "platform", "tool"} <= set(cat.names)
    assert len(cat["platform"].links) == 1 and len(cat["platform"].ports) >= 4
    assert len(cat["tool"].links) == 1 and len(cat["tool"].ports) == 1 and cat["tool"].links[0].end_effector


def test_robmat_screws_point_form():
    t = builtin_catalog()["robmat"]
    S = t.joints[0].twists
    assert np.allclose(S[0], twist_from_point([0, 0, -1], [0, 0, 0]))
    assert np.allclose(S[1], [0, -1, 0, L / 2, 0, 0])  # v2 = (+L/2, 0, 0)
    assert np.allclose(S[2], [1, 0, 0, 0, L / 2, 0])  # v3 = (0, +L/2, 0)
    assert np.allclose(t.joints[0].home_matrix, H_E0)


def test_robmat_seed_literal():
    t = builtin_catalog()["robmat_seed"]
    S = t.joints[0].twists
    assert np.allclose(S[1], [0, -1, 0, -L / 2, 0, 0]) and np.allclose(S[2], [1, 0, 0, 0, -L / 2, 0])
    H2 = np.array([[1, 0, 0, 0], [0, 0, -1, -W / 2], [0, 1, 0, 0], [0, 0, 0, 1]])
    H3 = np.array([[1, 0, 0, 0], [0, 0, 1, W / 2], [0, -1, 0, 0], [0, 0, 0, 1]])
    assert np.allclose(t.port(1).matrix, np.eye(4)) and np.allclose(t.port(4).matrix, np.eye(4))
    assert np.allclose(t.port(2).matrix, H2) and np.allclose(t.port(6).matrix, H2)
    assert np.allclose(t.port(3).matrix, H3) and np.allclose(t.port(5).matrix, H3)


def test_robmat_ports_face_centred():
    """Every port of the default type sits at the centre of a prism face, z outward."""
    t = builtin_catalog()["robmat"]
    for p in t.ports:
        T = p.matrix
        pos, z = T[:3, 3], T[:3, 2]
        assert np.isclose(np.linalg.norm(pos), W / 2)
        assert np.allclose(z, pos / np.linalg.norm(pos))  # outward normal
    assert [p.link for p in t.ports] == ["base"] * 3 + ["end"] * 3
    assert np.allclose(t.port(1).matrix[:3, 2], [0, 0, -1])  # port 1 faces away from the module


def _good():
    return json.loads(json.dumps(builtin_catalog()["robmat"].model_dump(mode="json")))


@pytest.mark.parametrize(
    "mutate, field, reason",
    [
        (lambda d: d["ports"][0].update(number=2), "", "port numbers repeat"),
        (lambda d: d["ports"][0].update(link="nope"), "", "unknown link"),
        (lambda d: d["joints"][0]["axes"][0].update(w=[0, 0, 2]), "joints.0", "axis 0: w must be a unit vector"),
        (lambda d: d["joints"][0].update(type="r"), "joints.0", "has 1 axes"),
        (lambda d: d["ports"][1].update(gender="unisex"), "ports.1.gender", "expected "),
        (lambda d: d["ports"][2].update(T_link_port=[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
         "ports.2.T_link_port", "rigid"),
        (lambda d: d["joints"][0].update(home=[[1, 0, 0, "x/2"], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "", "unknown parameter"),
        (lambda d: d.update(twists=[5]), "", "twists"),
    ],
)
def test_malformed_type_refused_with_file_field_reason(tmp_path, mutate, field, reason):
    d = _good()
    d["name"] = "mine"
    mutate(d)
    p = tmp_path / "mine.json"
    p.write_text(json.dumps(d))
    with pytest.raises(CatalogError) as e:
        load_catalog_file(p)
    msg = str(e.value)
    assert str(p) in msg and reason in msg and field in msg


def test_user_catalog_adds_type(tmp_path):
    d = _good()
    d["name"] = "mini"
    d["parameters"] = {"L": 0.08, "w": 0.03}
    d["ports"][0]["gender"] = "male"
    d["ports"][3]["T_link_port"] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, "w/2"], [0, 0, 0, 1]]
    p = tmp_path / "mini.json"
    p.write_text(json.dumps(d))
    cat = load_catalog_file(p)
    assert "mini" in cat and "robmat" in cat
    assert np.isclose(cat["mini"].port(4).matrix[2, 3], 0.015)


def test_not_json_refused(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{nope")
    with pytest.raises(CatalogError, match="not valid JSON"):
        load_catalog_file(p)


def test_expression_evaluator_is_arithmetic_only():
    with pytest.raises(CatalogError):
        parse_module_type({**_good(), "joints": [{**_good()["joints"][0], "home": [["__import__('os')", 0, 0, 0]] * 4}]})
