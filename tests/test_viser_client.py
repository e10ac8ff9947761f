"""Tests for designer.testing.ViserTestClient against a real viser server."""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from typing import Any, Callable

import numpy as np
import pytest
import viser

from designer.testing import ViserTestClient, decode_frame, look_at_wxyz
from designer.testing._mirror import _wxyz_to_matrix


def _wait_until(condition: Callable[[], Any], timeout: float = 5.0) -> Any:
    """Poll server-side state (which the client cannot observe)."""
    deadline = time.monotonic() + timeout
    while True:
        result = condition()
        if result:
            return result
        if time.monotonic() > deadline:
            raise TimeoutError(f"condition not met within {timeout}s")
        time.sleep(0.005)


@dataclasses.dataclass
class App:
    server: viser.ViserServer
    slider: Any
    base: Any
    box: Any
    markdown: Any
    download_payload: bytes
    lock: threading.Lock = dataclasses.field(default_factory=threading.Lock)
    uploads: list[tuple[str, bytes]] = dataclasses.field(default_factory=list)
    clicks: list[Any] = dataclasses.field(default_factory=list)


@pytest.fixture
def app():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        base = server.scene.add_frame("/base", position=(1.0, 0.0, 0.0))
        server.scene.add_frame("/base/arm/tip", position=(1.0, 0.0, 0.5))
        box = server.scene.add_box("/target", dimensions=(0.2, 0.2, 0.2), position=(0.0, 0.0, 2.0))
        markdown = server.gui.add_markdown("## Status\nAll good")
        rng = np.random.default_rng(0)
        state = App(
            server=server,
            slider=None,
            base=base,
            box=box,
            markdown=markdown,
            download_payload=rng.bytes(250_000),
        )

        add_button = server.gui.add_button("Add frame")

        @add_button.on_click
        def _(event: viser.GuiEvent) -> None:
            server.scene.add_frame("/added", position=(0.0, 2.0, 0.0))

        slider = server.gui.add_slider("Angle", min=0.0, max=3.2, step=0.01, initial_value=0.0)

        @slider.on_update
        def _(event: viser.GuiEvent) -> None:
            theta = slider.value
            base.wxyz = (np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2))

        state.slider = slider

        upload = server.gui.add_upload_button("Upload design")

        @upload.on_upload
        def _(event: viser.GuiEvent) -> None:
            with state.lock:
                state.uploads.append((upload.value.name, upload.value.content))

        download_button = server.gui.add_button("Export")

        @download_button.on_click
        def _(event: viser.GuiEvent) -> None:
            assert event.client is not None
            # Small chunks: exercise multi-part reassembly.
            event.client.send_file_download(
                "design.bin", state.download_payload, chunk_size=100_000
            )

        notify_button = server.gui.add_button("Save")

        @notify_button.on_click
        def _(event: viser.GuiEvent) -> None:
            assert event.client is not None
            event.client.add_notification("Saved", "Design saved to disk.", color="green")

        @box.on_click
        def _(event: viser.SceneNodePointerEvent) -> None:
            with state.lock:
                state.clicks.append(event)

        yield state
    finally:
        server.stop()


@pytest.fixture
def client(app: App):
    with ViserTestClient.connect(app.server, timeout=5.0) as c:
        yield c
        assert c.errors == []  # Every received message was mirrored cleanly.


def test_replay_contains_initial_state(app: App, client: ViserTestClient) -> None:
    # Scene: explicit nodes, the implicit (virtual) intermediate frame, world axes.
    names = client.scene_names()
    for name in ("/base", "/base/arm", "/base/arm/tip", "/target", "/WorldAxes"):
        assert name in names
    assert client.scene_names("/base") == ["/base", "/base/arm", "/base/arm/tip"]
    assert client.scene_node("/base/arm").virtual
    target = client.scene_node("/target")
    assert target.type == "BoxMessage"
    assert target.props["dimensions"] == pytest.approx([0.2, 0.2, 0.2])
    assert target.clickable
    np.testing.assert_allclose(client.world_position("/base/arm/tip"), [2.0, 0.0, 0.5])
    np.testing.assert_allclose(client.world_position("/target"), [0.0, 0.0, 2.0])

    # GUI.
    assert client.gui_by_label("Angle").kind == "slider"
    assert client.gui_value("Angle") == 0.0
    assert client.gui_by_label("Upload design").type == "GuiUploadButtonMessage"
    assert client.markdown_contents() == ["## Status\nAll good"]
    assert client.gui_elements("markdown")[0].content == "## Status\nAll good"

    # Raw stream.
    assert client.messages_of_type("ReplayDoneMessage")
    assert client.bytes_received > 0 and client.frames_received > 0

    # The camera message made us a real client.
    _wait_until(lambda: len(app.server.get_clients()) == 1)
    camera = next(iter(app.server.get_clients().values())).camera
    np.testing.assert_allclose(camera.position, [3.0, 3.0, 3.0])


def test_click_button_adds_scene_node(client: ViserTestClient) -> None:
    assert not client.has_scene_node("/added")
    client.click_button("Add frame")
    client.wait_for(lambda: client.has_scene_node("/added"), timeout=3.0)
    node = client.scene_node("/added")
    assert node.type == "FrameMessage"
    np.testing.assert_allclose(client.world_position("/added"), [0.0, 2.0, 0.0])


def test_slider_moves_frame(app: App, client: ViserTestClient) -> None:
    client.set_gui_value("Angle", np.pi / 2)
    assert client.gui_value("Angle") == pytest.approx(np.pi / 2)  # Local echo, like a browser.

    # /base rotates 90 deg about +Z; the tip is (1, 0, 0.5) in /base's frame.
    def tip_moved() -> bool:
        return np.allclose(client.world_position("/base/arm/tip"), [1.0, 1.0, 0.5], atol=1e-6)

    client.wait_for(tip_moved, timeout=3.0)
    T = client.world_transform("/base/arm/tip")
    np.testing.assert_allclose(T[:3, :3], _wxyz_to_matrix((np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4))), atol=1e-9)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    assert app.slider.value == pytest.approx(np.pi / 2)


def test_upload_reaches_server_intact(app: App, client: ViserTestClient) -> None:
    content = os.urandom(1_300_000)  # Three 512 KiB parts, like a browser.
    client.upload_file("Upload design", "robot.json", content)
    _wait_until(lambda: app.uploads)
    with app.lock:
        assert app.uploads == [("robot.json", content)]


def test_empty_upload(app: App, client: ViserTestClient) -> None:
    client.upload_file("Upload design", "empty.txt", b"")
    _wait_until(lambda: app.uploads)
    assert app.uploads == [("empty.txt", b"")]


def test_download_arrives_intact(app: App, client: ViserTestClient) -> None:
    client.click_button("Export")
    download = client.wait_for_download("design.bin", timeout=3.0)
    assert download.content == app.download_payload
    assert download.mime_type == "application/octet-stream"
    assert len(download.parts) == 3
    assert [d.filename for d in client.downloads] == ["design.bin"]


def test_notification_arrives(client: ViserTestClient) -> None:
    client.click_button("Save")
    note = client.wait_for_notification("Saved", timeout=3.0)
    assert note.body == "Design saved to disk."
    assert note.color == "green"
    assert [n.title for n in client.notifications] == ["Saved"]


def test_scene_node_click_reaches_handler(app: App, client: ViserTestClient) -> None:
    client.click_scene_node("/target", screen_pos=(0.25, 0.75))
    _wait_until(lambda: app.clicks)
    event = app.clicks[0]
    assert event.target.name == "/target"
    assert event.client is not None
    np.testing.assert_allclose(event.ray_origin, [3.0, 3.0, 3.0])
    expected_direction = np.array([-3.0, -3.0, -1.0]) / np.linalg.norm([-3.0, -3.0, -1.0])
    np.testing.assert_allclose(event.ray_direction, expected_direction)
    assert event.screen_pos == pytest.approx((0.25, 0.75))

    # A frame without on_click is not clickable by a browser.
    with pytest.raises(RuntimeError, match="not clickable"):
        client.click_scene_node("/base")


def test_server_side_changes_are_mirrored(app: App, client: ViserTestClient) -> None:
    app.slider.value = 1.0  # Server-side value change -> GuiUpdateMessage.
    app.markdown.content = "Updated"
    app.box.color = (0, 255, 0)  # -> SceneNodeUpdateMessage.
    app.base.visible = False
    client.wait_for(
        lambda: client.gui_value("Angle") == 1.0
        and client.markdown_contents() == ["Updated"]
        and list(client.scene_node("/target").props["color"]) == [0, 255, 0]
        and not client.is_visible("/base/arm/tip"),
        timeout=3.0,
    )
    assert client.scene_node("/base/arm/tip").visible  # Own flag; hidden via parent.

    app.base.remove()  # Removes the whole subtree.
    app.slider.remove()
    client.wait_for(
        lambda: not client.scene_names("/base") and not client.gui_all_by_label("Angle"),
        timeout=3.0,
    )
    assert client.has_scene_node("/target")


def test_client_scoped_node_shadows_server_node(app: App, client: ViserTestClient) -> None:
    _wait_until(lambda: app.server.get_clients())
    handle = next(iter(app.server.get_clients().values()))
    private = handle.scene.add_frame("/target", position=(5.0, 0.0, 0.0))
    client.wait_for(lambda: client.scene_node("/target").type == "FrameMessage", timeout=3.0)
    assert client.scene_node("/target").owner != ""
    np.testing.assert_allclose(client.world_position("/target"), [5.0, 0.0, 0.0])

    # Server-scoped updates go to the shadowed variant...
    app.box.position = (0.0, 0.0, 3.0)
    private.remove()
    # ...which reappears, with its up-to-date pose, when the private one goes.
    # (Shared-scene and per-client messages travel in two streams, so the
    # removal and the pose update may arrive in either order.)
    client.wait_for(lambda: client.scene_node("/target").type == "BoxMessage"
                    and np.allclose(client.world_position("/target"), [0.0, 0.0, 3.0]), timeout=3.0)


def test_lookup_errors_are_helpful(client: ViserTestClient) -> None:
    with pytest.raises(KeyError, match="Add frame"):
        client.gui_by_label("Does not exist")
    with pytest.raises(KeyError, match="/target"):
        client.scene_node("/targte")
    with pytest.raises(TypeError, match="click_button"):
        client.set_gui_value("Export", True)
    # Predicates may take the client; lookup errors mean "not yet".
    assert client.wait_for(lambda c: c.gui_by_label("Angle"), timeout=1.0).kind == "slider"
    with pytest.raises(TimeoutError, match="never"):
        client.wait_for(lambda: False, timeout=0.05, message="never")


def test_disabled_input_is_not_usable(app: App, client: ViserTestClient) -> None:
    app.slider.disabled = True
    client.wait_for(lambda: client.gui_by_label("Angle").disabled, timeout=3.0)
    with pytest.raises(RuntimeError, match="disabled"):
        client.set_gui_value("Angle", 0.5)


def test_byte_counters_and_binary_arrays(app: App, client: ViserTestClient) -> None:
    mark = client.mark()
    points = np.random.default_rng(1).uniform(-1, 1, size=(1000, 3)).astype(np.float32)
    colors = np.full((1000, 3), 200, dtype=np.uint8)
    app.server.scene.add_point_cloud(
        "/cloud", points=points, colors=colors, precision="float32"
    )
    client.wait_for(lambda: client.has_scene_node("/cloud"), timeout=3.0)
    assert client.bytes_since(mark) >= points.nbytes + colors.nbytes
    assert client.frames_since(mark) >= 1
    assert "PointCloudMessage" in [m["type"] for m in client.messages_since(mark)]
    props = client.scene_node("/cloud").props
    np.testing.assert_array_equal(props["points"].reshape(-1, 3), points)
    np.testing.assert_array_equal(props["colors"].reshape(-1, 3), colors)


def test_second_client_gets_replay_and_wait_idle(app: App, client: ViserTestClient) -> None:
    client.click_button("Add frame")
    client.wait_for(lambda: client.has_scene_node("/added"), timeout=3.0)
    with ViserTestClient.connect(app.server.get_port(), timeout=5.0) as other:
        assert other.has_scene_node("/added")
        other.wait_idle(quiet=0.05, timeout=3.0)
    assert other.closed


def test_decode_frame_and_camera_helpers() -> None:
    import msgspec
    import zstandard

    inner = msgspec.msgpack.encode(
        {
            "messages": [{"type": "X", "a": {"__binary_index": 0, "dtype": "<f4"}}],
            "binaryBufferLengths": [8],
        }
    )
    compressed = zstandard.ZstdCompressor().compress(inner)
    header = len(inner).to_bytes(8, "little") + len(compressed).to_bytes(8, "little")
    offset = 16 + len(compressed)
    padding = b"\0" * ((8 - offset % 8) % 8)
    frame = header + compressed + padding + np.array([1.5, -2.0], np.float32).tobytes()
    (message,) = decode_frame(frame)
    assert message["type"] == "X"
    np.testing.assert_array_equal(message["a"], [1.5, -2.0])

    # OpenCV camera convention: +Z looks at the target, +Y points down.
    R = _wxyz_to_matrix(look_at_wxyz((3.0, 3.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)))
    np.testing.assert_allclose(R[:, 2], -np.ones(3) / np.sqrt(3), atol=1e-12)
    assert R[2, 1] < 0  # Image "down" has a negative world-Z component.
