"""The rounded-box mesh and the room (pure numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap.render import meshes


def _place(verts, he, r):
    c, n = verts[:, :3].astype(float), verts[:, 3:].astype(float)
    return c * (np.asarray(he) - r) + r * n, n


@pytest.mark.parametrize("segments", [1, 2, 4])
def test_rounded_box_fills_its_half_extents_with_outward_triangles(segments):
    v, idx = meshes.rounded_box(segments)
    assert v.shape[1] == meshes.BOX_VERTEX_FLOATS and idx.max() < len(v)
    np.testing.assert_allclose(np.linalg.norm(v[:, 3:], axis=1), 1.0, atol=1e-6)
    he, r = np.array([0.3, 0.2, 0.1]), 0.04
    p, n = _place(v, he, r)
    np.testing.assert_allclose(p.max(axis=0), he, atol=1e-6)
    np.testing.assert_allclose(p.min(axis=0), -he, atol=1e-6)
    tri = p[idx.reshape(-1, 3)]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(face_n, axis=1)
    ok = area > 1e-10
    # Counter-clockwise seen from outside: geometric normal agrees with the vertex normals.
    mean_n = n[idx.reshape(-1, 3)].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", face_n[ok], mean_n[ok]) > 0)
    # Closed surface: every edge is shared by exactly two triangles (by position).
    key = np.round(p, 6)
    edges = {}
    for a, b, c in idx.reshape(-1, 3):
        for e0, e1 in ((a, b), (b, c), (c, a)):
            k = tuple(sorted((tuple(key[e0]), tuple(key[e1]))))
            if k[0] != k[1]:
                edges[k] = edges.get(k, 0) + 1
    assert set(edges.values()) == {2}


def test_rounded_box_with_radius_equal_to_half_extent_is_a_sphere():
    v, _ = meshes.rounded_box(3)
    p, n = _place(v, (0.07, 0.07, 0.07), 0.07)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.07, atol=1e-7)
    np.testing.assert_allclose(p / 0.07, n, atol=1e-6)


def test_room_floor_at_zero_with_the_screen_in_front():
    room = meshes.room(front_m=6.0)
    assert room.shape[1] == meshes.ROOM_VERTEX_FLOATS and len(room) % 3 == 0
    floor = room[room[:, 5] > 0.5]
    np.testing.assert_allclose(floor[:, 2], 0.0)
    screen = room[room[:, 9] < 0]
    assert len(screen) == 6 and np.all(screen[:, 1] > 5.9) and np.all(screen[:, 4] < -0.5)
    np.testing.assert_allclose(np.linalg.norm(room[:, 3:6], axis=1), 1.0, atol=1e-6)
