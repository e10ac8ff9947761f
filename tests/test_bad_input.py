"""Bad input (issue 7, items 7-11, and mesh names): refused with what is
wrong and where, as a DesignerError, up front, within documented limits."""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designer.cli import main
from designer.core import (
    CatalogError,
    Design,
    DesignerError,
    FileFormatError,
    aim_document,
    builtin_catalog,
    design_document,
    design_from_aim_data,
    dumps,
    load,
    load_catalog_file,
    model_of,
    paper_fig3b_aim,
    parse_module_type,
    tol,
)
from designer.examples import fig3b_ring
from designer.model import limits

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def design_bytes(modules, connections=(), **extra) -> bytes:
    return json.dumps({"format": "modular-designer/design", "version": 1, "modules": list(modules),
                       "connections": list(connections), **extra}).encode()


def robmats(n: int, prefix: str = "m"):
    return [{"id": f"{prefix}{i + 1}", "type": "robmat"} for i in range(n)]


def conn(a, pa, b, pb, twist=0):
    return {"a": {"module": a, "port": pa}, "b": {"module": b, "port": pb}, "twist": twist}


def refused(fn, *args, cls=DesignerError, **kw) -> str:
    """The message of the DesignerError ``fn`` raises (any other exception fails)."""
    with pytest.raises(cls) as e:
        fn(*args, **kw)
    return str(e.value)


def robmat_type(**over) -> dict:
    d = json.loads(json.dumps(builtin_catalog()["robmat"].model_dump(mode="json")))
    d["name"] = "mine"
    d.update(over)
    return d


def with_home_entry(expr) -> dict:
    """robmat with one entry of its joint's home pose replaced by ``expr``."""
    d = robmat_type(parameters={"L": 0.12, "w": 0.05})
    d["joints"][0]["home"][0][3] = expr
    return d


# ----------------------------------------------------------------- item 7
@pytest.mark.parametrize("depth", [1000, 100_000])
def test_deep_json_is_refused_not_a_recursion_error(depth):
    msg = refused(load, b"[" * depth + b"]" * depth, "deep.json", cls=FileFormatError)
    assert msg.startswith("deep.json: ") and f"nested {depth} deep" in msg and f"at most {limits.json_depth}" in msg
    inner = b'{"format": "modular-designer/design", "version": 1, "title": ' + b"[" * depth + b"]" * depth + b"}"
    assert f"at most {limits.json_depth}" in refused(load, inner, "x", cls=FileFormatError)


def test_json_depth_limit_is_exact():
    def nested(depth: int) -> bytes:  # the top-level object is depth 1
        return (b'{"format": "modular-designer/design", "version": 1, "modules": [], "title": '
                + b"[" * (depth - 1) + b"]" * (depth - 1) + b"}")

    at = refused(load, nested(limits.json_depth), "x", cls=FileFormatError)
    assert "at title" in at and "nested" not in at  # parsed; refused for the title's type
    over = refused(load, nested(limits.json_depth + 1), "x", cls=FileFormatError)
    assert f"nested {limits.json_depth + 1} deep" in over
    # Brackets inside strings are text, not nesting.
    d = load(design_bytes(robmats(1), title="[" * 5000 + "{" * 5000))
    assert len(d.modules) == 1


def test_deep_json_catalog_file_is_refused(tmp_path):
    p = tmp_path / "cat.json"
    p.write_text("[" * 5000 + "]" * 5000)
    assert f"at most {limits.json_depth}" in refused(load_catalog_file, p, cls=CatalogError)


def test_huge_numbers_in_json_are_refused():
    big = design_bytes(robmats(1), joint_values={"m1": [0, 0, "BIG"]}).replace(b'"BIG"', b"9" * 5000)
    assert "digits" in refused(load, big, "x", cls=FileFormatError)
    inf = design_bytes(robmats(1)).replace(b'"modules"', b'"title": 1e999, "modules"')
    assert "too large" in refused(load, inf, "x", cls=FileFormatError)
    nan = design_bytes(robmats(1), joint_values={"m1": [0, 0, float("nan")]})
    assert "NaN" in refused(load, nan, "x", cls=FileFormatError)


@pytest.mark.parametrize("expr", ["-" * 3000 + "1", "-" * 300_000 + "1", "(" * 3000 + "1" + ")" * 3000],
                         ids=["minus3000", "minus300000", "parens3000"])
def test_long_expression_is_refused_before_parsing(expr):
    msg = refused(parse_module_type, with_home_entry(expr), "mine.json", cls=CatalogError)
    assert "mine.json" in msg and "joints.0.home.0.3" in msg
    assert f"at most {limits.expression_chars} characters" in msg and f"has {len(expr)}" in msg


def test_expression_length_limit_is_exact():
    n = limits.expression_chars
    ok = parse_module_type(with_home_entry("0.06" + " " * (n - 4)))
    assert ok.joints[0].home[0][3] == 0.06
    msg = refused(parse_module_type, with_home_entry("0.06" + " " * (n - 3)), cls=CatalogError)
    assert f"at most {n} characters" in msg


def test_expression_tree_size_and_depth_are_limited():
    deep = "-" * (limits.expression_depth + 5) + "1"
    assert "nested" in refused(parse_module_type, with_home_entry(deep), cls=CatalogError)
    wide = "+".join(["1"] * 60)  # 60 numbers, 59 additions: well over the node limit
    assert f"at most {limits.expression_nodes}" in refused(parse_module_type, with_home_entry(wide), cls=CatalogError)


def test_aim_entry_out_of_range_is_refused_with_where():
    doc = paper_fig3b_aim()
    doc["matrix"][1][1] = 10**19
    msg = refused(design_from_aim_data, doc, "big.json", cls=FileFormatError)
    assert "big.json: at matrix.1.1 (L2, J2)" in msg and str(10**19) in msg
    assert f"-1, 0, 1 or a port number up to {limits.port_number}" in msg
    doc["matrix"][1][1] = -2
    assert "at matrix.1.1" in refused(design_from_aim_data, doc, "big.json", cls=FileFormatError)


def test_aim_entry_range_is_exact():
    doc = paper_fig3b_aim()
    doc["matrix"][1][1] = limits.port_number  # in range: refused later, for the port
    assert "robmat has no port 999" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)
    doc["matrix"][1][1] = limits.port_number + 1
    assert "port number up to" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)


def test_file_size_is_checked_before_reading(tmp_path):
    p = tmp_path / "huge.json"
    with p.open("wb") as f:
        f.truncate(limits.file_bytes + 1)  # sparse: costs no disk, and would not parse
    msg = refused(load, p, cls=FileFormatError)
    assert str(p) in msg and f"{limits.file_bytes + 1} bytes" in msg and f"at most {limits.file_bytes}" in msg
    assert "at most" in refused(load_catalog_file, p, cls=CatalogError)
    upload = b" " * (limits.file_bytes + 1)
    assert "at most" in refused(load, upload, "up.json", cls=FileFormatError)
    # Exactly at the limit: read (and refused for what it holds).
    doc = design_bytes(robmats(1))
    at = doc + b" " * (limits.file_bytes - len(doc))
    assert len(load(at).modules) == 1


# ----------------------------------------------------------------- item 8
def test_module_count_is_limited_up_front():
    msg = refused(load, design_bytes([{"id": "m", "type": "robmat"}] * 40_000), "dup.json", cls=FileFormatError)
    assert msg == f"dup.json: at modules: a design holds at most {limits.modules} modules, this file has 40000"


def test_module_limit_is_exact():
    d = load(design_bytes(robmats(limits.modules)))
    assert len(d.modules) == limits.modules and len(d.roots) == limits.modules
    msg = refused(load, design_bytes(robmats(limits.modules + 1)), "x", cls=FileFormatError)
    assert f"at most {limits.modules} modules, this file has {limits.modules + 1}" in msg


def test_connection_count_is_limited_up_front():
    conns = [conn("m1", 4, "m2", 1)] * (limits.connections + 1)
    msg = refused(load, design_bytes(robmats(2), conns), "x", cls=FileFormatError)
    assert f"at most {limits.connections} connections, this file has {limits.connections + 1}" in msg


def test_duplicate_ids_are_named():
    mods = robmats(3) + robmats(2)
    assert "at modules: module ids repeat: m1, m2" in refused(load, design_bytes(mods), "x", cls=FileFormatError)


def test_limit_sized_tree_and_chain_load():
    n = limits.modules
    ids = [f"m{i + 1}" for i in range(n)]
    tree = [conn(ids[(i - 1) // 3], 4 + (i - 1) % 3, ids[i], 1) for i in range(1, n)]
    d = load(design_bytes(robmats(n), tree))
    assert len(d.modules) == n and len(d.connections) == n - 1 and len(d.roots) == 1
    assert d.connections[0].a.module == "m1" and d.connections[0].b.module == "m2"


def grid(k: int, bad: int | None = None):
    """k x k platforms side to side: (k-1)^2 rigid loops (twist 2 along x)."""
    ids = [[f"p{r}_{c}" for c in range(k)] for r in range(k)]
    conns = []
    for r in range(k):
        for c in range(k):
            if c + 1 < k:
                conns.append(conn(ids[r][c], 2, ids[r][c + 1], 4, twist=2))
            if r + 1 < k:
                conns.append(conn(ids[r][c], 3, ids[r + 1][c], 5))
    if bad is not None:
        conns[bad]["twist"] = 0
    return [{"id": m, "type": "platform"} for row in ids for m in row], conns


def test_many_rigid_loops_are_checked():
    mods, conns = grid(24)
    d = load(design_bytes(mods, conns))
    assert len(d.connections) == len(conns)
    assert [(c.a.module, c.b.module) for c in d.connections][:2] == [("p0_0", "p0_1"), ("p0_0", "p1_0")]
    mods, conns = grid(24, bad=len(conns) - 1)
    msg = refused(load, design_bytes(mods, conns), "g.json", cls=FileFormatError)
    assert re.match(r"g\.json: at connections\.\d+: connect p\d+_\d+:\d to p\d+_\d+:\d: this loop holds only rigid "
                    r"links and its port frames are [\d.]+ mm and [\d.]+ deg apart; twist \d would close it$", msg), msg


def test_bulk_checks_refuse_as_the_editor_does():
    """The file reader refuses what the editor refuses, in the editor's words."""
    mods = robmats(4)
    ring = [conn("m1", 6, "m3", 5), conn("m1", 4, "m2", 4), conn("m3", 4, "m4", 1, twist=2), conn("m2", 5, "m4", 2)]
    # The breadth-first walk attaches m3, m2, then m4 to m3; m2:5-m4:2 closes the ring (and twist 0 does not).
    built = Design().place("robmat").attach("robmat", 4, ("m1", 4)).attach("robmat", 5, ("m1", 6)) \
        .attach("robmat", 1, ("m3", 4), twist=2)
    editor = refused(built.connect, ("m2", 5), ("m4", 2), twist=0)
    assert refused(load, design_bytes(mods, ring), "x", cls=FileFormatError) == f"x: at connections.3: {editor}"
    ring[3]["twist"] = 2
    closed = built.connect(("m2", 5), ("m4", 2), twist=2)
    editor = refused(closed.connect, ("m1", 6), ("m3", 5))
    msg = refused(load, design_bytes(mods, ring + [conn("m1", 6, "m3", 5)]), "x", cls=FileFormatError)
    assert msg == f"x: at connections.4: {editor}"
    editor = refused(built.attach, "robmat", 9, ("m4", 4))
    bad = ring + [{"a": {"module": "m4", "port": 4}, "b": {"module": "m5", "port": 9}}]
    assert refused(load, design_bytes(robmats(5), bad), "x", cls=FileFormatError) == f"x: at connections.4: {editor}"
    cat = [robmat_type(name="stiff", twists=[0, 2])]
    bad = ring + [conn("m4", 4, "m5", 1, twist=3)]
    msg = refused(load, design_bytes(robmats(4) + [{"id": "m5", "type": "stiff"}], bad, catalog=cat), "x")
    assert "at connections.4: attach stiff port 1 to m4:4: twist 3 is not allowed by stiff" in msg


def ring_doc(k: int, chain: int, q: dict | None = None) -> bytes:
    """A chain of robmat modules with k rings of three robmat modules hung
    from it, each closed through the wrists: k loops through joints."""
    ids = [f"c{i}" for i in range(chain)]
    mods = [{"id": m, "type": "robmat"} for m in ids]
    conns = [conn(ids[i - 1], 4, ids[i], 1) for i in range(1, chain)]
    for r in range(k):
        a, b, c = f"r{r}a", f"r{r}b", f"r{r}c"
        mods += [{"id": x, "type": "robmat"} for x in (a, b, c)]
        conns += [conn(ids[r], 5, a, 3), conn(a, 4, b, 1), conn(b, 4, c, 1), conn(a, 2, c, 6, twist=1)]
    jv = {f"r{r}{x}": list(q[f"r0{x}"]) for r in range(k) for x in "abc"} if q else {}
    return design_bytes(mods, conns, joint_values=jv)


@pytest.fixture(scope="module")
def closed_ring():
    """Joint values closing one ring to machine precision (the solve on
    reading, then Gauss-Newton steps), keyed r0a, r0b, r0c."""
    d = load(ring_doc(1, 1))  # a small file: its open loop is solved on reading
    model, q = model_of(d), d.q_vector()
    free = sorted({a for c in model.chords for a in c.axes})
    for _ in range(4):
        r = model.closure_residual(model.fk(q))
        J = np.stack([(model.closure_residual(model.fk(q + 1e-7 * np.eye(len(q))[a])) - r) / 1e-7 for a in free], 1)
        q[free] -= np.linalg.lstsq(J, r, rcond=None)[0]
    return d.with_q_vector(q).q_by_module


def test_loops_through_joints_in_files(closed_ring):
    from tests.strategies import loop_design

    d = loop_design()
    assert load(dumps(design_document(d)).encode()) == d  # closed values: kept as they are
    doc = json.loads(dumps(design_document(d)))
    doc["joint_values"] = {}  # open: solved on reading, by the editor's own solver
    d2 = load(json.dumps(doc).encode())
    assert d2.modules == d.modules and d2.connections == d.connections and d2.q_vector().any()
    model = model_of(d2)
    assert np.linalg.norm(model.closure_residual(model.fk(d2.q_vector()))) < 10 * tol.closure
    n = limits.joint_loops
    assert len(load(ring_doc(n, n, closed_ring)).modules) == 4 * n
    msg = refused(load, ring_doc(n + 1, n + 1, closed_ring), "x", cls=FileFormatError)
    assert f"at most {n} loops through joints" in msg and "at connections." in msg


def test_open_loops_are_solved_only_in_small_files(closed_ring):
    big = limits.solve_modules  # one ring on a chain: solve_modules + 3 modules
    msg = refused(load, ring_doc(1, big), "x", cls=FileFormatError)
    # (the walk attaches r0c to r0a by their wrists, so r0b:4-r0c:1 closes the loop)
    assert f"x: at connections.{big + 1}: the loop through joints it closes is open at the file's joint values" in msg
    assert f"at most {limits.solve_modules} modules" in msg
    assert len(load(ring_doc(1, big, closed_ring)).modules) == big + 3
    assert len(load(ring_doc(1, big - 3)).modules) == big  # at the limit: solved
    many = limits.solve_loops + 1
    assert "is open at the file's joint values" in refused(load, ring_doc(many, many), "x", cls=FileFormatError)
    assert len(load(ring_doc(limits.solve_loops, limits.solve_loops)).modules) == 4 * limits.solve_loops


# ----------------------------------------------------------------- item 9
def full_aim() -> dict:
    return json.loads(dumps(aim_document(fig3b_ring())))


def _set(path):
    def edit(doc, value):
        *head, last = path
        x = doc
        for k in head:
            x = x[k]
        x[last] = value
    return edit


@pytest.mark.parametrize("path, value, says", [
    (("joints", 3, "type"), "s", "at joints.3.type: the file says 's', its design section gives 'c'"),
    (("joints", 0, "type"), "r", "at joints.0.type: the file says 'r', its design section gives 's'"),
    (("links", 2, "type"), "F", "at links.2.type: the file says 'F', its design section gives 'P'"),
    (("links", 2, "label"), "L9", "at links.2.label: the file says 'L9', its design section gives 'L3'"),
    (("joints", 1, "ends", 0, "port"), 5, "at joints.1.ends.0.port: the file says 5, its design section gives 4"),
    (("joints", 1, "twist"), 1, "at joints.1.twist: the file says 1, its design section gives 0"),
    (("links", 0, "module"), "m2", "at links.0.module: the file says 'm2', its design section gives 'm1'"),
    (("joints", 0, "axes"), ["J1_q1"], "at joints.0.axes: the file says ['J1_q1'], its design section gives"),
])
def test_full_aim_contradicting_its_design_is_refused(path, value, says):
    doc = full_aim()
    _set(path)(doc, value)
    msg = refused(design_from_aim_data, doc, "f.json", cls=FileFormatError)
    assert msg.startswith("f.json: ") and says in msg


def test_full_aim_with_other_counts_or_without_extras():
    doc = full_aim()
    doc["links"].pop()
    doc["matrix"].pop()
    assert "at links: the file lists 7 links, its design section gives 8" in \
        refused(design_from_aim_data, doc, "f.json", cls=FileFormatError)
    doc = full_aim()
    for e in doc["links"] + doc["joints"]:  # extras are optional: without them it still agrees
        for k in ("module", "link", "joint", "axes", "twist", "ends"):
            e.pop(k, None)
        e["note"] = "kept for other programs"
    assert design_from_aim_data(doc, "f.json") == fig3b_ring()


def test_full_aim_matrix_must_agree():
    doc = full_aim()
    doc["matrix"][1][1] = 5
    assert "row L2, column J2: file 5, design gives 4" in refused(design_from_aim_data, doc, "f", cls=FileFormatError)


# ---------------------------------------------------------------- item 10
@pytest.mark.parametrize("expr, says", [
    ("True", "'True' is not a number"),
    ("False + 1", "'False' is not a number"),
    ("None", "'None' is not a number"),
    ("'a' * 2", "is not a number"),
    ("(-1)**0.5", "cannot evaluate '(-1)**0.5': it has no real value"),
    ("1/0", "cannot evaluate '1/0': it divides by zero"),
    ("w/(L - L)", "divides by zero"),
    ("10**400", f"cannot evaluate '10**400': it raises to the power 400 (at most {limits.exponent:g})"),
    ("1e308*10", "cannot evaluate '1e308*10': the result is too large"),
    ("1e200 * 1e200", "the result is too large"),
    ("x/2", "unknown parameter 'x'"),
    ("w[0]", "not plain arithmetic"),
    ("__import__('os')", "not plain arithmetic"),
    ("w/", "cannot be read as arithmetic"),
])
def test_expression_errors_in_user_terms(expr, says):
    msg = refused(parse_module_type, with_home_entry(expr), "mine.json", cls=CatalogError)
    assert says in msg and "at joints.0.home.0.3" in msg
    assert "Tuple should" not in msg and "Value error" not in msg and "Traceback" not in msg


def test_numbers_not_booleans_or_strings():
    for bad in (True, None, "", [1]):
        msg = refused(parse_module_type, with_home_entry(bad), "mine.json", cls=CatalogError)
        assert "at joints.0.home.0.3" in msg and "number" in msg
    p = robmat_type(parameters={"L": "True", "w": 0.05})
    assert "at parameters.L: 'True' is not a number" in refused(parse_module_type, p, cls=CatalogError)


def test_catalog_file_expression_error_names_type_and_field(tmp_path):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps({"types": [robmat_type(), with_home_entry("(-1)**0.5")]}))
    msg = refused(load_catalog_file, p, cls=CatalogError)
    assert str(p) in msg and "at types.1.joints.0.home.0.3: cannot evaluate '(-1)**0.5': it has no real value" in msg


# ---------------------------------------------------------------- item 11
def run(*args):
    p = subprocess.run([sys.executable, "-m", "designer", *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_import_aim_refuses_a_module_type_that_cannot_pair_links(tmp_path):
    out = tmp_path / "d.json"
    code, stdout, err = run("import-aim", EX / "fig3b_bare_aim.json", "-o", out, "--module-type", "platform")
    assert code == 2 and not out.exists() and "Traceback" not in err
    assert err.count("error:") == 1 and "platform" in err and "robmat, robmat_seed" in err
    assert "1 link" in err  # the reason: platform is one rigid link, no internal joint


def test_import_aim_default_and_fitting_types_still_work(tmp_path):
    out = tmp_path / "d.json"
    assert main(["import-aim", str(EX / "fig3b_bare_aim.json"), "-o", str(out)]) == 0
    assert {m.type for m in load(out).modules} == {"robmat"}
    # The API without strictness keeps its behaviour: the preferred type where it fits.
    d = design_from_aim_data(paper_fig3b_aim(), "paper", module_type="platform")
    assert {m.type for m in d.modules} == {"robmat"}
    msg = refused(design_from_aim_data, paper_fig3b_aim(), "paper", module_type="platform", strict_module_type=True)
    assert "platform" in msg and "robmat" in msg


def test_import_aim_unknown_module_type(tmp_path):
    code, _, err = run("import-aim", EX / "fig3b_bare_aim.json", "-o", tmp_path / "d.json", "--module-type", "nope")
    assert code == 2 and "unknown module type 'nope'" in err and "Traceback" not in err


# -------------------------------------------------------------- mesh names
@pytest.mark.parametrize("mesh", [
    "../../x/secret.stl", "/etc/passwd", "a/../../b.stl", "..", "sub/../x.stl", "C:\\x.stl", "c:x.stl",
    "a\\b.stl", "a//b.stl", "a/", "/", "", "./x.stl", "x\x00.stl", "x\n.stl", "x\x7f.stl", "m" * 256,
], ids=lambda m: repr(m[:24]))
def test_mesh_must_be_a_relative_name(mesh):
    t = robmat_type()
    t["links"][0]["mesh"] = mesh
    msg = refused(parse_module_type, t, "mine.json", cls=CatalogError)
    assert "at links.0.mesh" in msg
    assert "must be a file name relative to a trusted mesh folder (no absolute paths, no '..')" in msg


def test_mesh_message_does_not_depend_on_the_file_existing():
    def msg(mesh):
        t = robmat_type()
        t["links"][0]["mesh"] = mesh
        return refused(parse_module_type, t, cls=CatalogError)

    there, missing = "../README.md", "../NOT_THERE.md"
    assert (ROOT / "static_meshes" / there).resolve().exists()
    assert msg(there).replace(there, "X") == msg(missing).replace(missing, "X")
    assert "mesh '../../x/secret.stl' must be a file name relative to a trusted mesh folder (no absolute " \
           "paths, no '..')" in msg("../../x/secret.stl")


@pytest.mark.parametrize("mesh", ["robmat_base.stl", "sub/dir/x.stl", "m" * 255, "a.b-c_d.obj", "..x.stl"],
                         ids=lambda m: repr(m[:24]))
def test_plain_relative_mesh_names_are_accepted(mesh):
    t = robmat_type()
    t["links"][0]["mesh"] = mesh
    assert parse_module_type(t).links[0].mesh == mesh


# ------------------------------------------------------------------ limits
def test_catalog_limits():
    t = robmat_type()
    t["ports"][0]["number"] = limits.port_number + 1
    assert "ports.0.number" in refused(parse_module_type, t, cls=CatalogError)
    many = {"types": [robmat_type(name=f"t{i}") for i in range(limits.catalog_types + 1)]}
    msg = refused(load, design_bytes(robmats(1), catalog=many["types"]), "x", cls=FileFormatError)
    assert f"at most {limits.catalog_types} module types" in msg


def test_module_id_length_is_limited():
    ok = "a" * limits.module_id_chars
    assert load(design_bytes([{"id": ok, "type": "robmat"}])).modules[0].id == ok
    msg = refused(load, design_bytes([{"id": ok + "a", "type": "robmat"}]), "x", cls=FileFormatError)
    assert "at modules.0.id" in msg


def test_aim_size_is_limited_up_front():
    n = limits.aim_links + 1
    doc = {"format": "modular-designer/aim", "version": 1, "links": [{"label": "L", "type": "P"}] * n,
           "joints": [], "matrix": [[]] * n}
    assert f"at most {limits.aim_links} links" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)
    side = 1100  # 1100 x 1100 > aim_entries
    doc = {"format": "modular-designer/aim", "version": 1,
           "links": [{"label": f"L{i}", "type": "P"} for i in range(side)],
           "joints": [{"label": f"J{i}", "type": "c"} for i in range(side)], "matrix": [[0] * side] * side}
    assert f"at most {limits.aim_entries} entries" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)


def test_aim_entries_are_whole_numbers():
    doc = paper_fig3b_aim()
    doc["matrix"][0][0] = True
    assert "at matrix.0.0" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)
    doc["matrix"][0][0] = "-1"
    assert "at matrix.0.0" in refused(design_from_aim_data, doc, "x", cls=FileFormatError)


# --------------------------------------------------------- property tests
JSON_LEAF = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-10**30, 10**30).map(lambda x: x * 10**20),
    st.sampled_from([10**19, -(10**19), 10**150, 1e308, -1e-320]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
    st.sampled_from(["robmat", "m1", "platform", "-1/0", "(-1)**0.5", "True", "9**9**9", "w/2", "../x.stl",
                     "x" * 3000, "-" * 2000 + "1", "[" * 100]),
)
JSON_VALUE = st.recursive(JSON_LEAF, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=6), kids, max_size=4)), max_leaves=12)


def _paths(x, prefix=()):
    yield prefix
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw, doc):
    """``doc`` with one to three fields replaced by random JSON (any type,
    huge numbers, long strings, expressions), nested deeper, or dropped."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        kind = draw(st.sampled_from(["replace", "nest", "drop"]))
        *head, last = path
        parent = doc
        for k in head:
            parent = parent[k]
        if kind == "replace":
            parent[last] = draw(JSON_VALUE)
        elif kind == "nest":
            parent[last] = _nest(parent[last], draw(st.integers(1, 90)))
        elif isinstance(parent, dict):
            del parent[last]
        else:
            parent.pop(last)
    return doc


def _nest(x, depth):
    for _ in range(depth):
        x = [x]
    return x


EXAMPLE_DOCS = [json.loads(p.read_text()) for p in sorted(EX.glob("*.json"))] + [full_aim()]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.sampled_from(range(len(EXAMPLE_DOCS))).flatmap(lambda i: mutated(EXAMPLE_DOCS[i])))
def test_mutated_files_give_designer_errors_only(doc):
    data = json.dumps(doc, allow_nan=True).encode()
    try:
        load(data, "fuzz.json")
    except DesignerError as e:
        assert str(e).startswith("fuzz.json")


ROBMAT = robmat_type()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated(ROBMAT))
def test_mutated_module_types_give_catalog_errors_only(t):
    try:
        parse_module_type(t, "fuzz")
    except CatalogError as e:
        assert str(e).startswith("fuzz")


ARITH = st.text(alphabet="0123456789+-*/().e wLpiTrueNonex_", max_size=40)


@settings(max_examples=300, deadline=None)
@given(ARITH)
def test_random_expressions_give_catalog_errors_only(expr):
    try:
        v = parse_module_type(with_home_entry(expr)).joints[0].home[0][3]
    except CatalogError as e:
        assert "at joints.0.home.0.3" in str(e) or "home" in str(e)
    else:
        assert isinstance(v, float)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_random_bytes_give_file_format_errors_only(data):
    try:
        load(data, "fuzz")
    except DesignerError:
        pass


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(t=mutated(ROBMAT))
def test_mutated_catalog_files_give_catalog_errors_only(tmp_path, t):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps({"types": [t]}, allow_nan=True))
    try:
        load_catalog_file(p)
    except CatalogError as e:
        assert str(p) in str(e)


# -------------------------------------------------------------------- CLI
def _bad_files(tmp_path):
    out = {}
    out["deep"] = b"[" * 5000 + b"]" * 5000
    out["digits"] = design_bytes(robmats(1), joint_values={"m1": [0, 0, "BIG"]}).replace(b'"BIG"', b"7" * 5000)
    out["modules"] = design_bytes([{"id": "m", "type": "robmat"}] * (limits.modules + 1))
    doc = paper_fig3b_aim()
    doc["matrix"][0][0] = 10**19
    out["aim-entry"] = json.dumps(doc).encode()
    doc = full_aim()
    doc["joints"][3]["type"] = "s"
    out["aim-design"] = json.dumps(doc).encode()
    out["expr"] = design_bytes([{"id": "m1", "type": "mine"}], catalog=[with_home_entry("-" * 3000 + "1")])
    paths = []
    for name, data in out.items():
        p = tmp_path / f"{name}.json"
        p.write_bytes(data)
        paths.append(p)
    return paths


def test_cli_bad_files_exit_2_with_one_error(tmp_path):
    for p in _bad_files(tmp_path):
        code, out, err = run("validate", p)
        assert code == 2, (p, out, err)
        assert err.startswith("error: ") and err.count("error:") == 1 and "Traceback" not in err, (p, err)
        assert str(p) in err


def test_cli_bad_catalog_exits_2(tmp_path):
    cat = tmp_path / "cat.json"
    cat.write_text(json.dumps(with_home_entry("True")))
    code, _, err = run("validate", EX / "fig4_two_chain.json", "--catalog", cat)
    assert code == 2 and err.count("error:") == 1 and "'True' is not a number" in err and "Traceback" not in err
