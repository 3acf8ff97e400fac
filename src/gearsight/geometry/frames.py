"""Frames and rotations.

All frames are right-handed and share the machine's z axis direction; see
``docs/conventions.md``.

* **gear frame** -- fixed to the gear: origin on the gear axis in the reference
  face, z along the axis into the gear body (z in [0, face_width]).
* **table frame** -- fixed to the rotary table; the gear is mounted with its
  axis on the table axis, so ``table_from_gear`` is the identity here.
* **machine frame** -- fixed to the CMM, z parallel to the table axis, origin on
  the table axis at the gear's reference face. At table angle omega,
  ``machine_from_table = rot_z(omega)`` (counter-clockwise positive seen from +z).

Functions named ``a_from_b`` return the matrix that maps coordinates in frame
*b* to frame *a*.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rot_z(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices about +z.

    Parameters
    ----------
    angle : array_like, shape (...)
        Rotation angle in rad, counter-clockwise seen from +z.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def rot_x(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices about +x, shape (..., 3, 3); angle in rad."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c
    out[..., 1, 2] = -s
    out[..., 2, 1] = s
    out[..., 2, 2] = c
    return out


def machine_from_gear(omega: ArrayLike) -> NDArray[np.float64]:
    """Map gear-frame coordinates to the machine frame at table angle omega.

    Parameters
    ----------
    omega : array_like, shape (...)
        Rotary-table angle in rad (paper eq 7: it adds to every tooth angle).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return rot_z(omega)


def rotate_z(vectors: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
    """Rotate vectors about +z without building matrices.

    Parameters
    ----------
    vectors : array_like, shape (..., 3)
    angle : array_like, broadcastable to ``vectors.shape[:-1]``
        Angle in rad.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    v = np.asarray(vectors, dtype=float)
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    x = c * v[..., 0] - s * v[..., 1]
    out = np.empty(x.shape + (3,))
    out[..., 0] = x
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    out[..., 2] = v[..., 2]
    return out


def unit(v: ArrayLike) -> NDArray[np.float64]:
    """Normalise vectors along the last axis, shape (..., 3)."""
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)
