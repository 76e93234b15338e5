"""Device axis remaps and the paper's Eq. 1 for Unity-frame output."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap.calibration.remap import (
    AxisRemap,
    axis_remap_matrix,
    axis_remap_quat,
    left_matrix,
    remap_matrix,
    remap_to_world,
    right_matrix,
    unity_from_world_point,
    unity_from_world_quat,
)
from imumocap.errors import ConfigError
from imumocap.geometry import quat

SEED = 4242


def test_identity_spec_is_identity():
    quat.assert_quat_close(axis_remap_quat("+x+y+z"), quat.IDENTITY, atol_rad=1e-12)


def test_spec_matrix_rows_name_device_axes():
    # our x = device +y, our y = device -x, our z = device +z
    np.testing.assert_array_equal(axis_remap_matrix("+y-x+z"), [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    # which is a -90 degree turn about z
    quat.assert_quat_close(axis_remap_quat("+y-x+z"), quat.about_z(-np.pi / 2), atol_rad=1e-12)


@pytest.mark.parametrize("spec", ["+x+y-z", "+y+x+z", "-x-y-z"])
def test_mirror_spec_is_config_error_naming_it(spec):
    with pytest.raises(ConfigError, match=r"determinant -1") as info:
        axis_remap_quat(spec)
    assert spec in str(info.value)


@pytest.mark.parametrize("spec", ["", "xyz", "+x+x+z", "+x+y", "+a+b+c", "+x+y+z+w"])
def test_malformed_spec_is_config_error(spec):
    with pytest.raises(ConfigError, match="axis remap"):
        axis_remap_quat(spec)


@pytest.mark.parametrize("spec", ["+y-x+z", "-y+x+z", "+z+x+y", "-x+z+y", "+x-y-z", "-z-y-x"])
def test_remap_is_basis_change_of_the_rotation(spec):
    rng = np.random.default_rng(SEED)
    p = axis_remap_matrix(spec)
    q_dev = quat.random(rng, (50,))
    q_ours = remap_to_world(axis_remap_quat(spec), q_dev)
    # R_ours = P R_dev P^T: the same physical rotation, components in our axes
    np.testing.assert_allclose(quat.to_matrix(q_ours), p @ quat.to_matrix(q_dev) @ p.T, atol=1e-12)
    np.testing.assert_allclose(remap_matrix(axis_remap_quat(spec)) @ q_dev.T, q_ours.T, atol=1e-12)


def test_left_right_matrices_are_hamilton_products():
    rng = np.random.default_rng(SEED)
    a, b = quat.random(rng, (20,)), quat.random(rng, (20,))
    ab = quat.multiply(a, b)
    np.testing.assert_allclose((left_matrix(a) @ b[..., None])[..., 0], ab, atol=1e-12)
    np.testing.assert_allclose((right_matrix(b) @ a[..., None])[..., 0], ab, atol=1e-12)


S = np.sqrt(0.5)
# Eq. 1 table: (w, x, y, z) -> (w, -x, -z, -y)
EQ1_TABLE = [
    ((1.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
    ((S, S, 0.0, 0.0), (S, -S, 0.0, 0.0)),
    ((S, 0.0, S, 0.0), (S, 0.0, 0.0, -S)),
    ((S, 0.0, 0.0, S), (S, 0.0, -S, 0.0)),
    ((0.5, 0.5, -0.5, 0.5), (0.5, -0.5, -0.5, 0.5)),
    ((0.1, 0.2, 0.3, 0.4), (0.1, -0.2, -0.4, -0.3)),
]


@pytest.mark.parametrize(("q", "expected"), EQ1_TABLE)
def test_eq1_table(q, expected):
    np.testing.assert_array_equal(unity_from_world_quat(q), expected)


def test_unity_point_swaps_y_and_z():
    np.testing.assert_array_equal(unity_from_world_point([1.0, 2.0, 3.0]), [1.0, 3.0, 2.0])


def test_eq1_commutes_with_rotating_points():
    # The Unity quaternion, read with the usual formula in Unity's components, moves the Unity
    # image of a point exactly as q moves the point in our world.
    rng = np.random.default_rng(SEED)
    q = quat.random(rng, (100,))
    p = rng.normal(size=(100, 3))
    lhs = np.einsum(
        "nij,nj->ni", quat.to_matrix(unity_from_world_quat(q)), unity_from_world_point(p)
    )
    np.testing.assert_allclose(lhs, unity_from_world_point(quat.rotate(q, p)), atol=1e-12)


@pytest.mark.parametrize("spec", ["+x+y+z", "+y-x+z", "+z+x+y", "-x-y+z"])
def test_axis_remap_object_matches_the_quaternion_form(spec):
    rng = np.random.default_rng(SEED)
    q = quat.random(rng, (4, 10))
    r = AxisRemap.from_spec(spec)
    np.testing.assert_allclose(r.apply(q), remap_to_world(axis_remap_quat(spec), q), atol=1e-12)
    assert r.is_identity == (spec == "+x+y+z")
