"""The scene half of ``ViserTestClient``: the mirrored scene tree, world poses, clicks and drags in 3-D."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ._mirror import (
    SceneNode,
    _ancestor_chain,
    _matrix_to_wxyz,
    _parent_name,
    _SceneEntry,
    _variant_rank,
)


class SceneMirror:
    """Mixin of ``ViserTestClient``: its scene queries and scene actions (state set up by the client)."""

    def _add_scene_node(self, m: dict[str, Any]) -> None:
        name = m["name"]
        node = SceneNode(
            name=name,
            type=m["type"],
            props=dict(m.get("props") or {}),
            owner=m.get("owner", "") or "",
            virtual=bool(m.get("virtual", False)),
        )
        entry = self._scene.get(name)
        if entry is None:
            pending = self._pending_pose.pop(name, None)
            if pending:
                node.position = pending.get("position", node.position)
                node.wxyz = pending.get("wxyz", node.wxyz)
            self._scene[name] = _SceneEntry(node)
        elif entry.effective.owner == node.owner:
            # Same-scope replacement: pose, visibility and bindings carry over.
            current = entry.effective
            node.position, node.wxyz, node.visible = current.position, current.wxyz, current.visible
            node.click_bindings, node.drag_bindings = current.click_bindings, current.drag_bindings
            entry.effective = node
        elif _variant_rank(node) >= _variant_rank(entry.effective):
            # The other scope's variant is shadowed; the new one starts fresh.
            entry.shadowed = entry.effective
            entry.effective = node
        else:
            entry.shadowed = node

    def _update_node(self, name: str, owner: str, **updates: Any) -> None:
        entry = self._scene.get(name)
        if entry is None:
            # The browser keeps poses of not-yet-created nodes.
            if "position" in updates or "wxyz" in updates:
                pending = self._pending_pose.setdefault(name, {})
                pending.update({k: updates[k] for k in ("position", "wxyz") if k in updates})
            return
        if entry.effective.owner == owner:
            target = entry.effective
        elif entry.shadowed is not None and entry.shadowed.owner == owner:
            target = entry.shadowed
        else:
            return
        props = updates.pop("props", None)
        if props:
            target.props.update(props)
        for key, value in updates.items():
            setattr(target, key, value)

    def _children(self, name: str) -> list[str]:
        return [n for n in self._scene if n != name and _parent_name(n) == name]

    def _remove_scene_subtree(self, name: str, owner: str) -> None:
        if name not in self._scene:
            return
        names: list[str] = []

        def collect(n: str) -> None:
            names.append(n)
            for child in self._children(n):
                collect(child)

        collect(name)
        for n in names:
            entry = self._scene.get(n)
            if entry is None:
                continue
            if entry.effective.owner == owner:
                shadowed = entry.shadowed
                if shadowed is None:
                    del self._scene[n]
                    continue
                if shadowed.virtual:
                    # A promoted virtual anchor keeps the departing pose.
                    shadowed.position = entry.effective.position
                    shadowed.wxyz = entry.effective.wxyz
                    shadowed.visible = True
                self._scene[n] = _SceneEntry(shadowed)
            elif entry.shadowed is not None and entry.shadowed.owner == owner:
                entry.shadowed = None

    def has_scene_node(self, name: str) -> bool:
        """Whether a scene node called ``name`` is currently displayed."""
        with self._cond:
            return name in self._scene

    def scene_node(self, name: str) -> SceneNode:
        """Snapshot of the displayed scene node called ``name``.

        Raises:
            KeyError: No such node (the message lists similar names).
        """
        with self._cond:
            entry = self._scene.get(name)
            if entry is None:
                parent = _parent_name(name)
                siblings = sorted(n for n in self._scene if _parent_name(n) == parent)
                raise KeyError(
                    f"no scene node {name!r}; nodes under {parent or '/'!r}: {siblings[:30]}"
                    f"{' ...' if len(siblings) > 30 else ''}"
                )
            return entry.effective._snapshot()

    def scene_names(self, prefix: str = "/") -> list[str]:
        """Sorted names of displayed scene nodes in the subtree ``prefix``.

        ``scene_names("/design")`` returns ``"/design"`` and every
        ``"/design/..."`` node, but not ``"/designer"``. The default
        returns every node.
        """
        base = prefix.rstrip("/")
        with self._cond:
            if base == "":
                return sorted(self._scene)
            return sorted(n for n in self._scene if n == base or n.startswith(base + "/"))

    def scene_nodes(self, prefix: str = "/") -> list[SceneNode]:
        """Snapshots of the nodes returned by :meth:`scene_names`."""
        with self._cond:
            return [self._scene[n].effective._snapshot() for n in self.scene_names(prefix)]

    def world_transform(self, name: str) -> np.ndarray:
        """4x4 world pose of a scene node.

        Composes the local poses along the name tree (``/a``, ``/a/b``,
        ``/a/b/c``), exactly as the browser parents three.js objects. The
        result is in viser's world frame (the root's display rotation set
        by ``set_up_direction`` is not included). Node ``scale`` props only
        scale the node's own geometry and are not included either.

        Raises:
            KeyError: The node does not exist.
        """
        with self._cond:
            if name not in self._scene:
                self.scene_node(name)  # Raises a helpful KeyError.
            T = np.eye(4)
            for ancestor in _ancestor_chain(name):
                entry = self._scene.get(ancestor)
                if entry is not None:
                    T = T @ entry.effective.local_transform
            return T

    def world_position(self, name: str) -> np.ndarray:
        """World position (3,) of a scene node; see :meth:`world_transform`."""
        return self.world_transform(name)[:3, 3].copy()

    def world_wxyz(self, name: str) -> tuple[float, float, float, float]:
        """World orientation quaternion (w, x, y, z) of a scene node."""
        return _matrix_to_wxyz(self.world_transform(name)[:3, :3])

    def is_visible(self, name: str) -> bool:
        """Whether a node is shown: its own flag and all its ancestors'."""
        with self._cond:
            if name not in self._scene:
                self.scene_node(name)
            for ancestor in _ancestor_chain(name):
                entry = self._scene.get(ancestor)
                if entry is not None and not entry.effective.visible:
                    return False
            return True

    @property
    def root_wxyz(self) -> tuple[float, float, float, float]:
        """Orientation of the scene root (set by ``scene.set_up_direction``)."""
        with self._cond:
            return self._root_wxyz

    def click_scene_node(
        self,
        name: str,
        *,
        instance_index: int | None = None,
        ray_origin: Sequence[float] | None = None,
        ray_direction: Sequence[float] | None = None,
        screen_pos: Sequence[float] = (0.5, 0.5),
        modifier: str | None = None,
        force: bool = False,
    ) -> None:
        """Click a scene node (sends ``SceneNodeClickMessage``), firing its
        ``on_click`` callbacks on the server.

        Args:
            name: Scene node name.
            instance_index: Instance for batched nodes (batched axes/meshes).
            ray_origin: Defaults to the simulated camera position.
            ray_direction: Defaults to the unit vector from ``ray_origin``
                towards the node's world position.
            screen_pos: Normalized OpenCV image coordinates of the click.
            modifier: Held keys, e.g. ``"shift"`` or ``"cmd/ctrl"``.
            force: Send even if the node has no matching click binding or
                is hidden (a browser would not).
        """
        with self._cond:
            node = self.scene_node(name)
            if not force:
                if not any(
                    b.get("modifier") == modifier and b.get("button", "left") == "left"
                    for b in node.click_bindings
                ):
                    raise RuntimeError(
                        f"scene node {name!r} is not clickable with modifier={modifier!r} "
                        f"(bindings: {list(node.click_bindings)}); pass force=True to send anyway"
                    )
                if not self.is_visible(name):
                    raise RuntimeError(f"scene node {name!r} is hidden; pass force=True to click it")
            target = self.world_position(name)
        origin = np.asarray(
            ray_origin if ray_origin is not None else self._camera.get("position", (0.0, 0.0, 0.0)),
            dtype=float,
        )
        if ray_direction is None:
            direction = target - origin
            norm = np.linalg.norm(direction)
            direction = direction / norm if norm > 1e-12 else np.array([0.0, 0.0, -1.0])
        else:
            direction = np.asarray(ray_direction, dtype=float)
        self.send_message(
            {
                "type": "SceneNodeClickMessage",
                "name": name,
                "instance_index": instance_index,
                "ray_origin": origin.tolist(),
                "ray_direction": direction.tolist(),
                "screen_pos": [float(v) for v in screen_pos],
                "modifier": modifier,
                # The browser echoes the owner of the displayed variant so the
                # server dispatches to exactly one scope (server vs. client).
                "owner": node.owner,
            }
        )

    def drag_transform_controls(
        self,
        name: str,
        targets: Sequence[tuple[Sequence[float], Sequence[float]]],
        *,
        owner: str | None = None,
    ) -> None:
        """Drag the transform controls (gizmo) ``name`` through ``targets``,
        each ``(wxyz, position)`` in its parent's frame, as the browser does:
        a drag-start message, one update per target, a drag-end message."""
        with self._cond:
            node = self.scene_node(name)
            own = node.owner if owner is None else owner
        self.send_message({"type": "TransformControlsDragStartMessage", "name": name, "owner": own})
        for wxyz, position in targets:
            self.send_message({"type": "TransformControlsUpdateMessage", "name": name,
                               "wxyz": tuple(float(x) for x in wxyz), "position": tuple(float(x) for x in position),
                               "owner": own})
        self.send_message({"type": "TransformControlsDragEndMessage", "name": name, "owner": own})
