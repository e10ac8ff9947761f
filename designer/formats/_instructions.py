"""Build instructions: one self-contained HTML file to print or follow at the bench.

``write_instructions(path, design, states, steps)`` writes a bill of
materials (modules by type, count and mass; connectors by gender) and then
one section per step (a placement, attach or connect of an assembly plan,
``designer.explore._plan``), each with a picture of the state after it: the
module the step brings highlighted, the two ports it docks numbered, the
connector twist drawn as an arc of quarter turns, and the pose to hold the
robot in where it is not the home pose. Pictures are PNGs inside the file
(data URIs): it needs nothing else, online or off.

Rendering. The links' own meshes (the catalog's, else their collision
boxes, spheres and cylinders) are drawn offscreen by OpenGL through
moderngl on an EGL context (Mesa's software rasteriser llvmpipe where there
is no GPU: no display, no window), with flat Lambert shading and a depth
buffer, from one camera that frames the finished robot, so every picture
shows the robot at the same scale and place. Numbers, arcs and labels are
drawn over the picture with Pillow. Every piece of text from a file (titles,
module ids, type names) is escaped with ``html.escape``.

May import designer.model, .physics and the rest of designer.formats.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ..model import Design, DesignerError, LinkRef, model_of

__all__ = ["render_states", "instructions_html", "write_instructions", "bill_of_materials"]

HIGHLIGHT = (235, 60, 50)
OTHER_GREY = 0.55  # the other modules' colours are mixed with grey by this much


# ------------------------------------------------------------------ geometry
def _primitive(shape):
    import trimesh

    kind = shape.type
    if kind == "box":
        m = trimesh.creation.box(extents=shape.size)
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=shape.radius)
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=shape.radius, height=shape.length, sections=24)
    elif kind == "capsule":
        m = trimesh.creation.capsule(radius=shape.radius, height=shape.length)
    else:
        return None
    m.apply_transform(shape.matrix)
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)


def _link_mesh(spec, meshes, cache: dict):
    key = (spec.mesh, id(spec))
    if key in cache:
        return cache[key]
    out = None
    if spec.mesh:
        try:
            md = meshes.load(spec.mesh)
            out = (md.vertices, md.faces)
        except DesignerError:
            out = None
    if out is None and isinstance(spec.collision, tuple):
        parts = [p for p in (_primitive(s) for s in spec.collision) if p is not None]
        if parts:
            vs, fs, n = [], [], 0
            for v, f in parts:
                vs.append(v)
                fs.append(f + n)
                n += len(v)
            out = (np.concatenate(vs), np.concatenate(fs))
    cache[key] = out
    return out


def _triangles(design: Design, highlight: set[str], meshes, cache: dict) -> np.ndarray:
    """(n, 9) float32 rows: position, flat normal, colour (0..1) of every triangle corner, in the world."""
    if not design.modules:
        return np.zeros((0, 9), dtype=np.float32)
    model = model_of(design)
    poses = model.fk(design.q_vector())
    rows = []
    for m in design.modules:
        t = design.catalog[m.type]
        for li, spec in enumerate(t.links):
            mesh = _link_mesh(spec, meshes, cache)
            if mesh is None:
                continue
            v, f = mesh
            T = poses[model.index[LinkRef(m.id, li)]]
            w = v.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
            tri = w[f]  # (k, 3, 3)
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            if m.id in highlight:
                c = np.array(HIGHLIGHT) / 255.0
            else:
                c = (1 - OTHER_GREY) * np.array(spec.color) / 255.0 + OTHER_GREY * 0.78
            k = len(f)
            block = np.empty((k, 3, 9))
            block[:, :, 0:3] = tri
            block[:, :, 3:6] = n[:, None, :]
            block[:, :, 6:9] = c
            rows.append(block.reshape(-1, 9))
    return np.concatenate(rows).astype(np.float32) if rows else np.zeros((0, 9), dtype=np.float32)


# ------------------------------------------------------------------ camera
def _look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:
        s = np.cross(f, (0.0, 1.0, 0.0))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    V = np.eye(4)
    V[0, :3], V[1, :3], V[2, :3] = s, u, -f
    V[:3, 3] = -V[:3, :3] @ eye
    return V


def _perspective(fovy: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / math.tan(fovy / 2)
    P = np.zeros((4, 4))
    P[0, 0], P[1, 1] = t / aspect, t
    P[2, 2], P[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    P[3, 2] = -1.0
    return P


def _camera(points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A view-projection matrix that frames ``points`` (the finished robot) from the front right, above."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.05)
    fovy = math.radians(35)
    direction = np.array([1.0, -1.4, 0.9])
    direction /= np.linalg.norm(direction)
    dist = radius / math.sin(fovy / 2) * 1.05
    eye = centre + direction * dist
    return _perspective(fovy, size[0] / size[1], dist / 20, dist * 4) @ _look_at(eye, centre)


def _project(M: np.ndarray, p: np.ndarray, size: tuple[int, int]) -> tuple[float, float]:
    h = M @ np.append(p, 1.0)
    x, y = h[0] / h[3], h[1] / h[3]
    return (x + 1) / 2 * size[0], (1 - y) / 2 * size[1]


# ------------------------------------------------------------------ rendering
_VERT = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec3 in_normal; in vec3 in_color;
out vec3 v_normal; out vec3 v_color;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); v_normal = in_normal; v_color = in_color; }
"""
_FRAG = """
#version 330
uniform vec3 light;
in vec3 v_normal; in vec3 v_color;
out vec4 f_color;
void main() {
  float d = abs(dot(normalize(v_normal), light));
  f_color = vec4(v_color * (0.35 + 0.65 * d), 1.0);
}
"""


class _Renderer:
    def __init__(self, size: tuple[int, int]):
        try:
            import moderngl
        except ImportError as e:  # pragma: no cover - an install without the renderer
            raise DesignerError(f"the instructions need moderngl to render pictures ({e}); run scripts/install.sh") from None
        try:
            self.ctx = moderngl.create_standalone_context(backend="egl")
        except Exception as e:  # glcontext raises plain Exceptions when EGL or Mesa is missing
            raise DesignerError(f"cannot open an offscreen OpenGL context (EGL, Mesa): {e}; scripts/install.sh "
                                "installs Mesa's EGL libraries") from None
        self.size = size
        self.prog = self.ctx.program(vertex_shader=_VERT, fragment_shader=_FRAG)
        samples = min(4, self.ctx.max_samples)
        self.ms = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer(size, samples=samples)],
                                       depth_attachment=self.ctx.depth_renderbuffer(size, samples=samples))
        self.out = self.ctx.simple_framebuffer(size)

    def draw(self, tris: np.ndarray, mvp: np.ndarray, floor: np.ndarray | None) -> "Image":  # noqa: F821
        from PIL import Image

        self.ms.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ms.clear(1.0, 1.0, 1.0, 1.0)
        self.prog["mvp"].write(mvp.T.astype("f4").tobytes())
        light = np.array([0.4, -0.5, 0.77])
        self.prog["light"].value = tuple(light / np.linalg.norm(light))
        for data in ([floor] if floor is not None else []) + [tris]:
            if data is None or not len(data):
                continue
            vbo = self.ctx.buffer(np.ascontiguousarray(data, dtype="f4").tobytes())
            vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 3f", "in_pos", "in_normal", "in_color")])
            vao.render()
            vao.release()
            vbo.release()
        self.ctx.copy_framebuffer(self.out, self.ms)
        raw = self.out.read(components=3)
        return Image.frombytes("RGB", self.size, raw).transpose(Image.Transpose.FLIP_TOP_BOTTOM)

    def release(self) -> None:
        self.ctx.release()


def _floor_quad(design: Design, points: np.ndarray, meshes) -> np.ndarray | None:
    from ..physics import floor_height

    env = design.env
    if env.floor is None:
        return None
    z = floor_height(design, meshes) if env.floor.z == "auto" else float(env.floor.z)
    if z is None:
        return None
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = max(float(np.linalg.norm(hi - lo)) * 0.3, 0.05)
    x0, x1, y0, y1 = lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad
    z -= 1e-4
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y0), (x1, y1), (x0, y1)]
    return np.array([[x, y, z, 0, 0, 1, 0.9, 0.9, 0.86] for x, y in corners], dtype=np.float32)


def _port_world(design: Design, module: str, port: int) -> tuple[np.ndarray, np.ndarray] | None:
    if not design.has_module(module):
        return None
    t = design.type_of(module)
    spec = t.port(port)
    model = model_of(design)
    T = model.fk(design.q_vector())[model.index[LinkRef(module, t.link_index(spec.link))]] @ spec.matrix
    return T[:3, 3], T[:3, :3]


def _overlay(img, design: Design, step: dict, M: np.ndarray, size: tuple[int, int]):
    """The two ports numbered (the module's in the highlight colour) and the twist as an arc."""
    from PIL import ImageDraw

    draw = ImageDraw.Draw(img)
    if step.get("port") is None:
        return img
    here = _port_world(design, step["module"], step["port"])
    there = _port_world(design, step["to"]["module"], step["to"]["port"])
    if here is None or there is None:
        return img
    p, R = here
    cx, cy = _project(M, p, size)
    r = max(10, size[0] // 32)
    # The port's x axis, turned by k quarter turns about its normal: the arc from x to the turned x.
    scale = float(np.linalg.norm(p - there[0])) + 0.02
    ax = _project(M, p + R[:, 0] * scale, size)
    ang0 = math.atan2(ax[1] - cy, ax[0] - cx)
    k = int(step.get("twist") or 0)
    arc_r = 2.2 * r
    box = [cx - arc_r, cy - arc_r, cx + arc_r, cy + arc_r]
    if k:
        draw.arc(box, math.degrees(ang0), math.degrees(ang0) + 90 * k, fill=(30, 90, 200), width=3)
        end = ang0 + math.radians(90 * k)
        ex, ey = cx + arc_r * math.cos(end), cy + arc_r * math.sin(end)
        tx, ty = -math.sin(end), math.cos(end)
        draw.polygon([(ex + 8 * tx, ey + 8 * ty), (ex - 6 * math.cos(end) - 2 * tx, ey - 6 * math.sin(end) - 2 * ty),
                      (ex + 6 * math.cos(end) - 2 * tx, ey + 6 * math.sin(end) - 2 * ty)], fill=(30, 90, 200))
    draw.line([(cx, cy), (cx + arc_r * math.cos(ang0), cy + arc_r * math.sin(ang0))], fill=(30, 90, 200), width=2)
    draw.text((cx + arc_r + 4, cy - arc_r - 4), f"twist {k} x 90 deg", fill=(30, 90, 200))
    # Two numbered discs beside the docking point: the module's port (highlight) and the port it docks to.
    for (dx, dy), number, colour in (((-2.6 * r, 1.6 * r), step["port"], HIGHLIGHT),
                                     ((2.6 * r, 1.6 * r), step["to"]["port"], (60, 60, 60))):
        x, y = cx + dx, cy + dy
        draw.line([(cx, cy), (x, y)], fill=colour, width=2)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=(255, 255, 255), outline=colour, width=3)
        draw.text((x, y), str(number), fill=colour, anchor="mm")
    draw.ellipse([cx - 3, cy - 3, cx + 3, cy + 3], fill=(0, 0, 0))
    return img


def render_states(states: Sequence[Design], steps: Sequence[dict], *, meshes=None,
                  size: tuple[int, int] = (480, 360)) -> list[bytes]:
    """One PNG per state (the state after each step), all from one camera that frames the last state."""
    from ..model import default_mesh_library

    meshes = meshes or default_mesh_library()
    if not states:
        return []
    cache: dict = {}
    final = states[-1]
    everything = _triangles(final, set(), meshes, cache)
    points = everything[:, :3] if len(everything) else np.zeros((1, 3))
    M = _camera(points, size)
    floor = _floor_quad(final, points, meshes)
    r = _Renderer(size)
    out = []
    try:
        for d, step in zip(states, steps):
            lit = {step["module"]} if step.get("module") else set()
            img = r.draw(_triangles(d, lit, meshes, cache), M, floor)
            img = _overlay(img, d, step, M, size)
            buf = io.BytesIO()
            img.save(buf, format="PNG")
            out.append(buf.getvalue())
    finally:
        r.release()
    return out


# ------------------------------------------------------------------ the document
def bill_of_materials(design: Design) -> dict:
    """{"types": [{"type", "count", "mass_kg" (each), "total_kg"}], "ports": {gender: count},
    "connectors": {"male-female": n, ...}, "mass_kg": total}."""
    from ..physics._statics import link_inertial

    by_type: dict[str, int] = {}
    for m in design.modules:
        by_type[m.type] = by_type.get(m.type, 0) + 1
    rows = []
    for t, n in sorted(by_type.items()):
        spec = design.catalog[t]
        each = sum((link_inertial(link) or (0.0,))[0] for link in spec.links)
        rows.append({"type": t, "count": n, "mass_kg": each, "total_kg": each * n,
                     "ports": {g: sum(1 for p in spec.ports if p.gender == g) for g in ("male", "female", "genderless")}})
    ports: dict[str, int] = {"male": 0, "female": 0, "genderless": 0}
    for row in rows:
        for g, c in row["ports"].items():
            ports[g] += c * row["count"]
    conns: dict[str, int] = {}
    for c in design.connections:
        ga = design.type_of(c.a.module).port(c.a.port).gender
        gb = design.type_of(c.b.module).port(c.b.port).gender
        key = "-".join(sorted((ga, gb), key=("male", "female", "genderless").index))
        conns[key] = conns.get(key, 0) + 1
    return {"types": rows, "ports": ports, "connectors": conns, "mass_kg": sum(r["total_kg"] for r in rows)}


_CSS = """
body { font-family: sans-serif; margin: 2em; color: #222; max-width: 60em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #bbb; padding: 0.25em 0.6em; }
th { background: #eee; text-align: left; }
.step { page-break-inside: avoid; break-inside: avoid; border-top: 1px solid #ccc; padding-top: 0.6em; }
.step img { border: 1px solid #ddd; display: block; margin: 0.4em 0; }
.hold { background: #fff6d8; padding: 0.3em 0.6em; }
.key { color: #555; font-size: 0.9em; }
@media print { body { margin: 0.5cm; } }
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _hold(step: dict) -> str:
    """The pose to hold, in degrees, for the modules not at home; empty when every joint is at home."""
    parts = []
    for m, q in sorted(step.get("pose", {}).items()):
        if any(abs(v) > 1e-6 for v in q):
            parts.append(f"{_e(m)}: (" + ", ".join(f"{math.degrees(v):.0f}" for v in q) + ") deg")
    return "; ".join(parts)


def instructions_html(design: Design, steps: Sequence[dict], pictures: Sequence[bytes], *, title: str = "") -> str:
    bom = bill_of_materials(design)
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>Build instructions: {_e(title)}</title><style>{_CSS}</style></head><body>",
           f"<h1>Build instructions: {_e(title)}</h1>",
           f"<p>{len(design.modules)} modules, {len(design.connections)} connectors, {len(steps)} steps.</p>",
           "<h2>Bill of materials</h2>",
           "<table><tr><th>Module type</th><th>Count</th><th>Mass each (kg)</th><th>Mass (kg)</th>"
           "<th>Ports (male / female / genderless)</th></tr>"]
    for row in bom["types"]:
        p = row["ports"]
        out.append(f"<tr><td>{_e(row['type'])}</td><td>{row['count']}</td><td>{row['mass_kg']:.3f}</td>"
                   f"<td>{row['total_kg']:.3f}</td><td>{p['male']} / {p['female']} / {p['genderless']}</td></tr>")
    out.append(f"<tr><th>Total</th><th>{len(design.modules)}</th><th></th><th>{bom['mass_kg']:.3f}</th><th>"
               f"{bom['ports']['male']} / {bom['ports']['female']} / {bom['ports']['genderless']}</th></tr></table>")
    out.append("<table><tr><th>Connectors made</th><th>Count</th></tr>")
    for k, n in sorted(bom["connectors"].items()):
        out.append(f"<tr><td>{_e(k)}</td><td>{n}</td></tr>")
    out.append("</table>")
    out.append('<p class="key">In each picture the module of the step is red; the red disc is its port, the grey '
               "disc the port it docks to; the blue arc is the connector twist in quarter turns.</p>")
    for i, (step, png) in enumerate(zip(steps, pictures), 1):
        src = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        out.append(f'<div class="step"><h2>Step {i}: {_e(step["action"])}</h2><p>{_e(step["text"])}.</p>')
        if step.get("genders") and step.get("male_side"):
            side = step["module"] if step["male_side"] == "module" else step["to"]["module"]
            out.append(f"<p>Male side: {_e(side)}.</p>")
        if step.get("note"):
            out.append(f"<p>{_e(step['note'].capitalize())}.</p>")
        hold = _hold(step)
        if hold:
            out.append(f'<p class="hold">Hold the joints at {hold}.</p>')
        out.append(f'<img alt="{_e("the robot after step " + str(i))}" src="{src}"></div>')
    out.append("</body></html>")
    return "\n".join(out)


def write_instructions(path: Path, design: Design, states: Sequence[Design], steps: Sequence[dict], *,
                       title: str = "", meshes=None, size: tuple[int, int] = (480, 360)) -> list[bytes]:
    """Render the states and write the HTML file; returns the pictures (PNG bytes)."""
    pictures = render_states(states, steps, meshes=meshes, size=size)
    Path(path).write_text(instructions_html(design, steps, pictures, title=title), encoding="utf-8")
    return pictures
