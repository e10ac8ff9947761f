"""Framing the 3-D view: every link in the part of the canvas the panel leaves free.

viser's control panel floats over the canvas's right side (24 em = 384 px
at ``control_width="large"``, plus its margin), so a camera that centres the
robot on the canvas hides part of it. :func:`fit_camera` places the camera
(looking along a chosen direction) so that every given world point projects
inside the free part, with a margin: the smallest distance at which they all
fit (a bisection on the distance; the lateral offset is then the middle of
the interval the points allow), so the robot fills the free area.

Opening a design (an example, a file, a search result, or undoing /
redoing an open) frames it on every page; other edits keep each user's
camera. The panel's *View* buttons frame on demand from a standard
direction (front, side, top, iso) or the current one (Fit).

Sizes are CSS pixels, the panel's unit. viser's camera message gives the
canvas's drawing buffer instead: CSS pixels times the device pixel ratio,
which is 2 on most laptops' screens and which viser's client lowers by up to
a quarter while frames are slow. Each page's script (``_linking.BRIDGE_JS``)
reports the canvas's CSS size when it changes, and that is used once known
(``page_canvas``); a page framed before its report came is framed again when
it comes, if its camera is still where the framing put it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._events import PageEvent

PANEL_PX = 400
"""Canvas pixels the floating control panel covers on the right (384 px and its margin)."""
MOBILE_PX = 576
"""Below this canvas width viser shows the panel as a bottom sheet (mantine's xs breakpoint)."""
MARGIN_PX = 30
"""Free pixels kept around the framed robot."""

VIEWS: dict[str, tuple[float, float, float]] = {
    # From the robot towards the camera (world +Z up).
    "Front": (0.0, -1.0, 0.0),
    "Side": (1.0, 0.0, 0.0),
    "Top": (0.0, -0.02, 1.0),  # not exactly down the up axis: the orbit controls keep +Z up
    "Iso": (1.0, -1.2, 0.9),
}
VIEW_OPTIONS = ("Fit", *VIEWS)
WORLD_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CameraPose:
    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray


def free_ndc(width: float, height: float, panel_px: float = PANEL_PX,
             margin_px: float = MARGIN_PX) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) in normalised device coordinates of the canvas
    part the panel leaves free, less the margin (y up)."""
    width, height = max(float(width), 1.0), max(float(height), 1.0)
    free = width - (panel_px if width >= MOBILE_PX else 0.0)
    free = max(free, 0.3 * width)
    m = min(margin_px, 0.1 * free)
    return (-1.0 + 2.0 * m / width, -1.0 + 2.0 * (free - m) / width,
            -1.0 + 2.0 * m / height, 1.0 - 2.0 * m / height)


def fit_camera(points, direction, fov_y: float, width: float, height: float, *,
               panel_px: float = PANEL_PX) -> CameraPose:
    """A camera looking along ``-direction`` whose view holds every point
    inside the panel's free part of a ``width`` x ``height`` canvas (vertical
    field of view ``fov_y``, radians)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    back = np.asarray(direction, dtype=float)
    back = back / np.linalg.norm(back)
    fwd = -back
    right = np.cross(fwd, WORLD_UP)
    if np.linalg.norm(right) < 1e-6:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    ty = float(np.tan(fov_y / 2.0))
    tx = ty * float(width) / max(float(height), 1.0)
    xmin, xmax, ymin, ymax = free_ndc(width, height, panel_px)
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)  # where the centre goes (NDC)
    center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    r = max(float(np.linalg.norm(pts - center, axis=1).max()), 0.02)
    rel = pts - center
    a, b, s = rel @ right, rel @ up, rel @ fwd

    def camera_at(dist):  # on the line that shows the centre at (cx, cy), ``dist`` behind it
        return -cx * dist * tx, -cy * dist * ty

    def fits(dist):
        aP, bP = camera_at(dist)
        d = s + dist
        if np.any(d < 0.5 * r):  # no link nearer than half the size: a mild perspective
            return False
        x, y = (a - aP) / (d * tx), (b - bP) / (d * ty)
        return bool(np.all((x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)))

    # The bounding sphere inside the free cone always fits; then come closer while every point still does.
    half = min((xmax - xmin) / 2 * tx, (ymax - ymin) / 2 * ty)
    hi = r * np.sqrt(1.0 + 1.0 / half ** 2) * 1.05
    while not fits(hi) and hi < 1e4:
        hi *= 1.5
    lo = 0.25 * r
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    aP, bP = camera_at(hi)
    position = center + aP * right + bP * up - hi * fwd
    look_at = position + hi * fwd
    return CameraPose(position, look_at, WORLD_UP.copy())


def project(points, pose: CameraPose, fov_y: float, width: float, height: float) -> np.ndarray:
    """Pixel coordinates (x right, y down) of world points seen by ``pose``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    fwd = pose.look_at - pose.position
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, pose.up)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = pts - pose.position
    d = rel @ fwd
    ty = np.tan(fov_y / 2.0)
    tx = ty * width / height
    x = (rel @ right) / (d * tx)
    y = (rel @ up) / (d * ty)
    return np.stack([(x + 1.0) * 0.5 * width, (1.0 - y) * 0.5 * height], axis=1)


def opens_design(description: str) -> bool:
    """Whether a change's description says a design was opened (or an open undone / redone)."""
    for prefix in ("undo ", "redo "):
        if description.startswith(prefix):
            description = description[len(prefix):]
            break
    return description.startswith("open ")


def page_canvas(client, css: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """A page's canvas (width, height) in CSS pixels: ``css``, what its script reported, else the size
    viser's camera message gives (drawing-buffer pixels: right only at a device pixel ratio of 1). None
    before the page's first camera message."""
    if css is not None and css[0] > 0 and css[1] > 0:
        return float(css[0]), float(css[1])
    try:
        width, height = float(client.camera.image_width), float(client.camera.image_height)
    except (AssertionError, AttributeError):  # no camera message from this page yet
        return None
    return (width, height) if width > 0 and height > 0 else None


def frame_client(client, points, view: str | None = None, css: tuple[float, float] | None = None
                 ) -> CameraPose | None:
    """Point ``client``'s camera so that ``points`` fill the free part of its
    canvas, looking from ``view`` (a name of VIEWS; None or "Fit": the
    direction the camera looks from now). ``css``: the canvas's CSS size as
    the page reported it (``page_canvas``). None if the page has not yet
    said its canvas size."""
    cam = client.camera
    size = page_canvas(client, css)
    if size is None:
        return None
    width, height = size
    try:
        fov = float(cam.fov)
        position, look_at = np.asarray(cam.position, float), np.asarray(cam.look_at, float)
    except AssertionError:  # no camera message from this page yet
        return None
    if view in VIEWS:
        direction = np.asarray(VIEWS[view])
    else:
        direction = position - look_at
        if not np.all(np.isfinite(direction)) or np.linalg.norm(direction) < 1e-9:
            direction = np.asarray(VIEWS["Iso"])
    pose = fit_camera(points, direction, fov, width, height)
    with client.atomic():
        cam.up_direction = tuple(pose.up)
        cam.position = tuple(pose.position)
        cam.look_at = tuple(pose.look_at)
    return pose


class ViewControls:
    """The panel's *View* buttons: Fit, Front, Side, Top, Iso."""

    def __init__(self, page, gui):
        self.page = page
        self.buttons = gui.add_button_group("View", VIEW_OPTIONS,
                                            hint="Frame the design: from where you look now (Fit) or a standard view")
        buttons, app, cid = self.buttons, page.app, page.client.client_id

        async def clicked(event) -> None:  # records only; the view chosen is read now, in arrival order
            if event.client is None:
                return
            view = str(buttons.value)
            app.events.submit(PageEvent("action", cid, run=lambda: self.frame(view)))

        buttons.on_click(clicked)

    def frame(self, view: str | None = None) -> None:
        app = self.page.app
        self.page.frame(app.scene.frame_points(app.session.design, app.session.poses()), view)


__all__ = ["CameraPose", "PANEL_PX", "VIEWS", "VIEW_OPTIONS", "ViewControls", "fit_camera", "frame_client", "page_canvas",
           "free_ndc", "opens_design", "project"]
