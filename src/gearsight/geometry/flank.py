"""Flank surface of a helical involute gear: points, tangents and normals.

Implements section 4 of Smith & Zheng (2001), eqs 7-31, corrected where the
print is wrong (see ``docs/paper-notes.md``). Everything is vectorised: the
inputs broadcast against each other.

Flank sign Gamma (eq 22): +1 for the right flank, which lies on the clockwise
side (smaller polar angle) of the tooth centre seen from +z; -1 for the left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gearsight.geometry.gear import Gear

RIGHT = 1
LEFT = -1
FLANK_NAMES = {RIGHT: "right", LEFT: "left"}
FLANK_SIGNS = {"right": RIGHT, "left": LEFT}


def tooth_angle(gear: Gear, tooth: ArrayLike) -> NDArray[np.float64]:
    """Angle of the centre of tooth k at z = 0, omega = 0 (rad); eq 8.

    ``alpha_k = -2 pi (k - 1/2) / N``: teeth are numbered 1..N clockwise seen
    from +z, and angle 0 lies midway between tooth N and tooth 1.

    Parameters
    ----------
    gear : Gear
    tooth : array_like of int, shape (...)
        Tooth numbers 1..N.

    Returns
    -------
    ndarray, shape (...)
    """
    k = np.asarray(tooth, dtype=float)
    return -2.0 * np.pi * (k - 0.5) / gear.teeth


def tooth_centre_angle(
    gear: Gear, tooth: ArrayLike, z: ArrayLike, omega: ArrayLike = 0.0
) -> NDArray[np.float64]:
    """Polar angle alpha_o of the tooth centre line in the transverse plane at z (rad).

    ``alpha_o = alpha_k + psi_z + omega`` (eq 7) with the twist
    ``psi_z = z tan(psi) / (D_c / 2)`` (eq 9), z measured from the reference face.
    """
    return tooth_angle(gear, tooth) + np.asarray(z, float) * gear.twist_rate + np.asarray(omega)


@dataclass(frozen=True)
class FlankSample:
    """Points on the flank surface and their local frame.

    All arrays have shape (..., 3) in the machine frame at the given table
    angle (the gear frame when omega = 0).

    Attributes
    ----------
    position : ndarray
        Point r (mm), eqs 19-21.
    t_beta : ndarray
        Unit tangent to the transverse profile, increasing roll (eqs 23-25, corrected).
    t_psi : ndarray
        Unit tangent to the helix through the point, increasing z (eqs 26-30, corrected).
    normal : ndarray
        Outward unit normal, out of the tooth material into the tooth space
        (eq 31 corrected: ``Gamma * t_beta x t_psi / |t_beta x t_psi|``).
    """

    position: NDArray[np.float64]
    t_beta: NDArray[np.float64]
    t_psi: NDArray[np.float64]
    normal: NDArray[np.float64]


def profile_polar_angle(
    gear: Gear,
    tooth: ArrayLike,
    flank: ArrayLike,
    z: ArrayLike,
    roll: ArrayLike,
    omega: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """Polar angle of a flank point, ``alpha_o - Gamma alpha_x`` (rad); eqs 18-20.

    ``alpha_x = beta_o - (beta - atan(beta))`` is the angle from the tooth centre
    to the point, beta the roll angle (rad).
    """
    gamma = np.asarray(flank, dtype=float)
    beta = np.asarray(roll, dtype=float)
    alpha_x = gear.beta_o - (beta - np.arctan(beta))
    return tooth_centre_angle(gear, tooth, z, omega) - gamma * alpha_x


def flank_surface(
    gear: Gear,
    tooth: ArrayLike,
    flank: ArrayLike,
    z: ArrayLike,
    roll: ArrayLike,
    omega: ArrayLike = 0.0,
) -> FlankSample:
    """Evaluate the flank surface, its tangents and its outward normal.

    Parameters
    ----------
    gear : Gear
    tooth : array_like of int
        Tooth number k, 1..N.
    flank : array_like of int
        Gamma: +1 right flank, -1 left flank (eq 22).
    z : array_like
        Axial position from the reference face (mm).
    roll : array_like
        Roll angle beta >= 0 (rad); the radius is ``r_b sqrt(1 + beta^2)`` (eq 11).
    omega : array_like
        Rotary-table angle (rad).

    All inputs broadcast to a common shape (...).

    Returns
    -------
    FlankSample
        Arrays of shape (..., 3).

    Notes
    -----
    The profile tangent is the direction of ``d r / d beta = r_b beta u(theta_T)``
    with ``theta_T = alpha_o - Gamma beta_o + Gamma beta``: the radius to the
    point where the generating line touches the base circle. The helix tangent is
    ``(k u_perp(theta_P) + e_z) / sqrt(1 + k^2)`` with ``k = R tan(psi) / R_c``.
    Their cross product reduces to the closed form used here,
    ``n = Gamma (cos psi_b sin theta_T, -cos psi_b cos theta_T, sin psi_b)``,
    psi_b the signed base helix angle. Derivations: ``docs/paper-notes.md``.
    """
    gamma = np.asarray(flank, dtype=float)
    beta = np.asarray(roll, dtype=float)
    z = np.asarray(z, dtype=float)
    alpha_o = tooth_centre_angle(gear, tooth, z, omega)
    gamma, beta, z, alpha_o = np.broadcast_arrays(gamma, beta, z, alpha_o)
    radius = gear.base_radius * np.sqrt(1.0 + beta * beta)
    theta_p = alpha_o - gamma * (gear.beta_o - (beta - np.arctan(beta)))
    theta_t = alpha_o - gamma * gear.beta_o + gamma * beta
    cp, sp = np.cos(theta_p), np.sin(theta_p)
    ct, st = np.cos(theta_t), np.sin(theta_t)

    position = _stack3(radius * cp, radius * sp, z)
    t_beta = _stack3(ct, st, 0.0)
    k = radius * gear.twist_rate
    norm = np.sqrt(1.0 + k * k)
    t_psi = _stack3(-k * sp / norm, k * cp / norm, 1.0 / norm)
    psi_b = gear.base_helix_angle
    cb, sb = np.cos(psi_b), np.sin(psi_b)
    normal = _stack3(gamma * cb * st, -gamma * cb * ct, gamma * sb)
    return FlankSample(position=position, t_beta=t_beta, t_psi=t_psi, normal=normal)


def _stack3(x: NDArray, y: NDArray, z: ArrayLike) -> NDArray[np.float64]:
    """``np.stack([x, y, z], axis=-1)`` of arrays of x's shape (z may be a scalar), faster."""
    out = np.empty(np.shape(x) + (3,))
    out[..., 0] = x
    out[..., 1] = y
    out[..., 2] = z
    return out
