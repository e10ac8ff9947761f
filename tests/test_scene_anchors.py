"""Scene names stay short on long chains (issue 24): every ANCHOR_DEPTH levels a link frame hangs from
/design again, at its world pose, so a name has a bounded number of components and the page still
shows every link at its forward-kinematics pose, before and after a joint moves."""

from __future__ import annotations

import numpy as np

from designer.app._scene import ANCHOR_DEPTH, scene_parents
from designer.core import Design
from designer.model import model_of
from designer.testing import DesignerHarness


def chain(n: int) -> Design:
    d = Design().place("robmat")
    while len(d.modules) < n:
        d = d.attach("robmat", 1, (d.modules[-1].id, 4))
    return d


def test_scene_parents_cut_the_tree_every_anchor_depth():
    parent = np.array([-1] + list(range(99)))  # a chain of 100 links
    sp = scene_parents(parent)
    anchors = [i for i in range(100) if sp[i] < 0]
    assert anchors == list(range(0, 100, ANCHOR_DEPTH))
    assert all(sp[i] == parent[i] for i in range(100) if i not in anchors)
    tree = np.array([-1, 0, 0, 1, 1, 2, 2])  # shallow: nothing cut
    assert np.array_equal(scene_parents(tree), tree)


def _world_fk(d: Design) -> dict[tuple[str, str], np.ndarray]:
    model = model_of(d)
    P = model.fk(d.q_vector())
    return {(l.module, d.type_of(l.module).links[l.index].name): P[i] for i, l in enumerate(model.links)}


def test_a_long_chain_has_short_names_and_every_link_at_its_pose():
    d = chain(40)
    model = model_of(d)
    assert model.n_links > 2 * ANCHOR_DEPTH  # at least two anchors below the root
    with DesignerHarness(d) as h:
        page = h.page()
        frames = page.link_frames()
        assert len(frames) == model.n_links
        depth = max(n.count("/") for n in frames.values())
        assert depth == ANCHOR_DEPTH + 1, depth  # "/design" + at most ANCHOR_DEPTH link components
        under_design = [n for n in frames.values() if n.count("/") == 2]
        assert len(under_design) == 1 + (model.n_links - 1) // ANCHOR_DEPTH  # the root and each anchor
        for key, T in _world_fk(h.session.design).items():
            assert np.allclose(page.link_pose(*key), T, atol=1e-5), key
        leaf = (d.modules[-1].id, d.type_of(d.modules[-1].id).links[-1].name)
        before = page.link_pose(*leaf)
        page.move_slider("J1_q1", 25.0)  # the root's first joint: every link below moves
        after = _world_fk(h.session.design)
        assert not np.allclose(after[leaf], before, atol=1e-4)
        for key, T in after.items():
            assert np.allclose(page.link_pose(*key), T, atol=1e-5), key
