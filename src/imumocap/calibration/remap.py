"""Axis conventions at the edges: device axis remaps (into our world) and Unity output (Eq. 1).

Inside imumocap there is one world frame (right-handed, Z up, +Y toward the screen, +X to the
player's right), which is exactly the paper's sensor start-up frame. So the paper's Eq. 1 (sensor
frame to Unity's left-handed Y-up frame) is the *identity* inside our world: readings need no
Eq. 1 before calibration. Two conversions remain, each done once at its boundary:

* a device that reports its quaternions in another right-handed axis convention gets a signed axis
  permutation ``M`` (config ``axis_remap``, e.g. ``"+y-x+z"``): :func:`remap_to_world`
  applies ``M q M*``;
* Unity-frame consumers (VMC/OSC output and the like) get the paper's Eq. 1 verbatim:
  :func:`unity_from_world_quat` and :func:`unity_from_world_point`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imumocap.errors import ConfigError
from imumocap.geometry import quat

Array = NDArray[np.float64]

_SPEC_RE = re.compile(r"^([+-])([xyz])([+-])([xyz])([+-])([xyz])$")
_AXIS = {"x": 0, "y": 1, "z": 2}


def axis_remap_matrix(spec: str) -> Array:
    """The 3x3 signed permutation ``P`` of an axis-remap spec (``v_world = P v_device``).

    ``spec`` names, for each of OUR axes x, y, z in turn, the signed DEVICE axis that points that
    way: ``"+y-x+z"`` means our x is the device's +y, our y the device's -x, our z its +z, so
    ``P = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]``. ``"+x+y+z"`` is the identity.

    Raises
    ------
    ConfigError
        if the spec is not three signed, distinct axes, or if its determinant is -1 (a mirror:
        a left-handed device convention cannot be expressed as a rotation).
    """
    text = spec.strip().lower() if isinstance(spec, str) else ""
    m = _SPEC_RE.match(text)
    if m is None:
        raise ConfigError(
            f"axis remap {spec!r}: expected three signed axes such as '+x+y+z' or '+y-x+z'"
        )
    signs = [1.0 if m.group(i) == "+" else -1.0 for i in (1, 3, 5)]
    axes = [_AXIS[m.group(i)] for i in (2, 4, 6)]
    if len(set(axes)) != 3:
        raise ConfigError(f"axis remap {spec!r}: each of x, y, z must appear exactly once")
    p = np.zeros((3, 3))
    for row, (s, col) in enumerate(zip(signs, axes, strict=True)):
        p[row, col] = s
    det = float(np.linalg.det(p))
    if det < 0.0:
        raise ConfigError(
            f"axis remap {spec!r} has determinant -1 (a mirror, not a rotation); "
            "flip the sign of one axis to make it right-handed"
        )
    return p


def axis_remap_quat(spec: str) -> Array:
    """Quaternion ``M`` (4,) of a signed axis permutation spec (see :func:`axis_remap_matrix`).

    ``remap_to_world(M, q_devref_devsensor)`` then expresses a device reading in our axes.
    """
    return quat.from_matrix(axis_remap_matrix(spec))


def remap_to_world(q_M: ArrayLike, q_ref_sensor: ArrayLike) -> Array:
    """Basis change of a device's reported rotation into our axes: ``M q M*``.

    Parameters
    ----------
    q_M : ndarray (..., 4), unit quaternion (w, x, y, z)
        The device's remap from :func:`axis_remap_quat` (broadcasts, e.g. (10, 4) per bone).
    q_ref_sensor : ndarray (..., 4), unit quaternion (w, x, y, z)
        The reading in the device's own axis convention.

    Returns
    -------
    ndarray (..., 4): the same physical rotation with components in our axes.

    For the per-frame path prefer :class:`AxisRemap` (one matrix product) or fold the remap
    into :meth:`~imumocap.calibration.calibrate.Calibration.chain_matrices`.
    """
    return quat.multiply(quat.multiply(q_M, q_ref_sensor), quat.conjugate(q_M))


@dataclass(frozen=True, eq=False)
class AxisRemap:
    """A device's signed axis permutation, ready for the per-frame path.

    ``AxisRemap.from_spec("+y-x+z").apply(q)`` equals ``remap_to_world(axis_remap_quat(spec), q)``
    at the cost of one small matrix product.
    """

    spec: str
    q_M: Array = field(repr=False)
    matrix: Array = field(repr=False)

    @classmethod
    def from_spec(cls, spec: str) -> AxisRemap:
        q_m = axis_remap_quat(spec)
        m = remap_matrix(q_m)
        m.setflags(write=False)
        q_m.setflags(write=False)
        return cls(spec, q_m, m)

    @property
    def is_identity(self) -> bool:
        return bool(np.array_equal(self.matrix, np.eye(4)))

    def apply(self, q_ref_sensor: ArrayLike) -> Array:
        """``M q M*`` for readings (..., 4) in the device's convention."""
        return np.asarray(q_ref_sensor, dtype=np.float64) @ self.matrix.T


def remap_matrix(q_M: ArrayLike) -> Array:
    """The 4x4 matrix ``A`` (..., 4, 4) with ``A @ q == remap_to_world(q_M, q)``.

    Lets a frame loop fold a device remap into :meth:`Calibration.chain_matrices` once, so the
    whole per-frame remap and calibration is one matrix product.
    """
    m = np.asarray(q_M, dtype=np.float64)
    return left_matrix(m) @ right_matrix(quat.conjugate(m))


def left_matrix(q: ArrayLike) -> Array:
    """4x4 matrices (..., 4, 4) with ``left_matrix(a) @ b == multiply(a, b)``."""
    a = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(a, -1, 0)
    m = np.stack(
        (
            w, -x, -y, -z,
            x, w, -z, y,
            y, z, w, -x,
            z, -y, x, w,
        ),
        axis=-1,
    )  # fmt: skip
    return m.reshape((*a.shape[:-1], 4, 4))


def right_matrix(q: ArrayLike) -> Array:
    """4x4 matrices (..., 4, 4) with ``right_matrix(b) @ a == multiply(a, b)``."""
    b = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(b, -1, 0)
    m = np.stack(
        (
            w, -x, -y, -z,
            x, w, z, -y,
            y, -z, w, x,
            z, y, -x, w,
        ),
        axis=-1,
    )  # fmt: skip
    return m.reshape((*b.shape[:-1], 4, 4))


def unity_from_world_quat(q_world: ArrayLike) -> Array:
    """The paper's Eq. 1 verbatim: ``(w, x, y, z) -> (w, -x, -z, -y)``, for Unity-frame output.

    Unity is left-handed with Y up and Z into the screen; our world is right-handed with Z up and
    Y toward the screen. Points swap y and z (:func:`unity_from_world_point`), a mirror, and a
    mirror flips the sense of every rotation, hence the minus signs on the vector part. Inside our
    world this conversion is the identity and must not be applied to readings.
    """
    q = np.asarray(q_world, dtype=np.float64)
    return np.stack((q[..., 0], -q[..., 1], -q[..., 3], -q[..., 2]), axis=-1)  # Eq. 1


def unity_from_world_point(p_world: ArrayLike) -> Array:
    """A point or direction (..., 3) in Unity axes: ``(x, y, z) -> (x, z, y)`` (same metres)."""
    p = np.asarray(p_world, dtype=np.float64)
    return np.stack((p[..., 0], p[..., 2], p[..., 1]), axis=-1)
