"""The laser line scanner: a fan of emitter rays, a camera, and the stripe's allowable region.

A line scanner (issue 17) projects a flat fan of laser light, the *stripe*,
and images it with a camera set off from the fan plane. The model here is
built on the point laser of :mod:`gearsight.sight.probe`, whose parameters it
reuses with the same meaning (``docs/line-scanner.md``):

* the **sensor axis** is the approach vector ``a`` (unit, from the emitter
  towards the surface) and the orientation vector ``o`` (unit, normal to
  ``a``) points from the fan plane towards the camera;
* the **stripe direction** is ``s = a x o``; the fan plane is spanned by ``a``
  and ``s`` and every emitter ray is normal to ``o``;
* emitter ray j leaves the emitter E in direction
  ``d_j = cos(gamma_j) a + sin(gamma_j) s`` with fan angles ``gamma_j``
  equally spaced over ``[-fan/2, fan/2]`` (``points_per_line`` rays);
* the **depth** of a point P is measured along the sensor axis,
  ``depth = (P - E) . a``; the depth of field is the slab
  ``|depth - standoff| <= depth_of_field / 2``;
* the stripe at depth t is ``2 t tan(fan/2)`` long (the near, middle and far
  lengths are :meth:`LineSensor.stripe_lengths`);
* the **camera** (its projection centre) sits at ``C = E + b o`` with the
  baseline ``b = standoff C_o`` (``C_o = tan(theta)`` by default, theta the
  triangulation angle): the
  point laser's lens position (``docs/conventions.md``), so the camera ray
  from the stripe's middle point at the standoff has direction ``C_o o - a``;
* the **housing** (:class:`Housing`, optional) is the scanner's body: a box
  larger than the point laser's, in the scene's place of the probe body
  (:func:`scene_with_housing`);
* the **allowable region per stripe point** is the point laser's region
  (section 6 of Smith & Zheng 2001, eqs 32-36) evaluated with the ray's own
  direction ``d_j`` as the approach vector and ``o`` as the orientation
  vector (``o`` is normal to every ``d_j``).

Everything is pure and vectorised; frames are whatever frame the inputs are
given in (the callers use the gear frame). Lengths in mm, angles in rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gearsight.sight.probe import Probe, orientation_angles
from gearsight.sight.scene_spec import SceneSpec

#: Most rays per stripe the reader accepts (real scanners have up to a few thousand).
MAX_POINTS_PER_LINE = 100_000


def fan_angles(fan_angle: float, points_per_line: int) -> NDArray[np.float64]:
    """Fan angles ``gamma_j`` of the stripe's rays (rad), equally spaced.

    Parameters
    ----------
    fan_angle : float
        Full opening angle of the fan, ``0 < fan < pi`` (rad).
    points_per_line : int
        Number of rays n >= 2.

    Returns
    -------
    ndarray, shape (n,)
        ``gamma_j = fan (j / (n - 1) - 1/2)``, j = 0..n-1, ascending.
    """
    j = np.arange(points_per_line, dtype=float)
    return fan_angle * (j / (points_per_line - 1) - 0.5)


def stripe_direction(approach: ArrayLike, orientation: ArrayLike) -> NDArray[np.float64]:
    """Stripe direction ``s = a x o`` (unit when a and o are orthonormal), shape (..., 3)."""
    return np.cross(np.asarray(approach, dtype=float), np.asarray(orientation, dtype=float))


def emitter_rays(
    approach: ArrayLike, orientation: ArrayLike, gammas: ArrayLike
) -> NDArray[np.float64]:
    """Unit directions of the emitter rays, ``d_j = cos(gamma_j) a + sin(gamma_j) s``.

    Parameters
    ----------
    approach, orientation : array_like, shape (..., 3)
        Sensor axis a and orientation o (orthonormal), any one frame.
    gammas : array_like, shape (n,)
        Fan angles (rad), :func:`fan_angles`.

    Returns
    -------
    ndarray, shape (..., n, 3)
    """
    a = np.asarray(approach, dtype=float)[..., None, :]
    s = stripe_direction(approach, orientation)[..., None, :]
    g = np.asarray(gammas, dtype=float)[:, None]
    return np.cos(g) * a + np.sin(g) * s


def camera_position(emitter: ArrayLike, orientation: ArrayLike, baseline: float) -> NDArray:
    """Camera projection centre ``C = E + b o`` (mm), shape (..., 3)."""
    return np.asarray(emitter, dtype=float) + baseline * np.asarray(orientation, dtype=float)


def camera_rays(points: ArrayLike, camera: ArrayLike) -> NDArray[np.float64]:
    """Unit directions from stripe points to the camera, shape (..., 3).

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Stripe points (mm).
    camera : array_like, shape (..., 3)
        Camera centre (mm), broadcast against ``points``.
    """
    v = np.asarray(camera, dtype=float) - np.asarray(points, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def ray_depth_range(
    gammas: ArrayLike, standoff: float, depth_of_field: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Range along each emitter ray inside the depth of field (mm).

    A point at range rho on ray j has depth ``rho cos(gamma_j)``, so the
    slab ``[standoff - dof/2, standoff + dof/2]`` is
    ``rho in [near / cos(gamma_j), far / cos(gamma_j)]``.

    Returns
    -------
    rho_near, rho_far : ndarray, shape (n,)
    """
    c = np.cos(np.asarray(gammas, dtype=float))
    return (standoff - 0.5 * depth_of_field) / c, (standoff + 0.5 * depth_of_field) / c


def depth_along_axis(points: ArrayLike, emitter: ArrayLike, approach: ArrayLike) -> NDArray:
    """Depth ``(P - E) . a`` of points along the sensor axis (mm), shape (...)."""
    p = np.asarray(points, dtype=float) - np.asarray(emitter, dtype=float)
    return np.sum(p * np.asarray(approach, dtype=float), axis=-1)


def ray_orientation_angles(
    normal: ArrayLike, rays: ArrayLike, orientation: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(alpha, phi) of each stripe point with its own ray as the approach (eqs 32-35).

    Parameters
    ----------
    normal : array_like, shape (..., 3)
        Outward unit normals at the stripe points.
    rays : array_like, shape (..., 3)
        The emitter ray through each point, :func:`emitter_rays`.
    orientation : array_like, shape (..., 3)
        The sensor's o (normal to every ray of the fan).

    Returns
    -------
    alpha, phi : ndarray, shape (...)
    """
    return orientation_angles(normal, rays, orientation)


@dataclass(frozen=True)
class Housing:
    """The line scanner's housing: a box in the place of the scene's probe body (mm).

    In the probe frame of :class:`gearsight.sight.scene_parts.ProbeGeometry`
    (``e1 = o``, ``e2 = -a x o = -s``, ``e3 = -a``) the box spans
    ``[-margin, baseline + margin] x [-width/2, width/2] x [0, length]``: its
    front face holds the emitter (the reference point) and the camera window,
    its width runs along the stripe (the fan's exit window), and it reaches
    ``length`` back from the front face to the extension bar of the scene.

    Attributes
    ----------
    width : float
        Along the stripe direction s (mm).
    margin : float
        Beyond the emitter and the camera along o (mm).
    length : float
        From the front face back along -a (mm).
    """

    width: float
    margin: float
    length: float


def scene_with_housing(spec: SceneSpec, housing: Housing | None) -> SceneSpec:
    """The scene with the line scanner's housing as its probe body (unchanged for None).

    The scene's extension bar, head, quill and ram stay; only the box of the
    probe body takes the housing's width, margin and length.
    """
    if housing is None:
        return spec
    body = replace(spec.body, width=housing.width, margin=housing.margin, length=housing.length)
    return replace(spec, body=body)


@dataclass(frozen=True)
class LineSensor:
    """A laser line scanner built on a point-laser probe's parameters.

    Attributes
    ----------
    probe : Probe
        Standoff (mm, emitter to the middle of the depth of field along a),
        ``measuring_range`` = the depth of field (mm), the triangulation angle
        theta (rad) that places the camera, the allowable region applied to
        each ray, and the collision constants.
    fan_angle : float
        Full fan angle of the stripe (rad), in (0, pi).
    points_per_line : int
        Rays (points) per stripe, >= 2.
    line_rate : float
        Stripes per second (Hz).
    name, source : str
    housing : Housing or None
        The scanner's body for the scene's clearance checks; None keeps the
        scene file's probe body (the point laser's box).
    """

    probe: Probe
    fan_angle: float
    points_per_line: int
    line_rate: float
    name: str = ""
    source: str = ""
    housing: Housing | None = None

    def scene_spec(self, spec: SceneSpec) -> SceneSpec:
        """The scene this sensor is checked in: ``spec`` with the housing as its body."""
        return scene_with_housing(spec, self.housing)

    @property
    def standoff(self) -> float:
        """Emitter to the middle of the depth of field along a (mm)."""
        return self.probe.standoff

    @property
    def depth_of_field(self) -> float:
        """Full depth of the measuring slab along a (mm)."""
        return self.probe.measuring_range

    @property
    def baseline(self) -> float:
        """Emitter to camera along o, ``standoff C_o`` (mm), as the scene places the lens.

        ``C_o`` is the probe's receiver offset, ``tan(theta)`` unless the file sets it.
        """
        return self.probe.standoff * self.probe.collision.c_o

    @property
    def gammas(self) -> NDArray[np.float64]:
        """Fan angles of the rays (rad), shape (points_per_line,)."""
        return fan_angles(self.fan_angle, self.points_per_line)

    def stripe_length(self, depth: ArrayLike) -> NDArray[np.float64]:
        """Stripe length ``2 t tan(fan/2)`` at depth t (mm)."""
        return 2.0 * np.asarray(depth, dtype=float) * math.tan(0.5 * self.fan_angle)

    def stripe_lengths(self) -> tuple[float, float, float]:
        """Stripe lengths at the near end, the middle and the far end of the depth (mm)."""
        h = 0.5 * self.depth_of_field
        t = np.array([self.standoff - h, self.standoff, self.standoff + h])
        near, mid, far = self.stripe_length(t)
        return float(near), float(mid), float(far)

    def point_spacing(self, depth: float) -> float:
        """Largest distance between neighbouring rays at depth t, normal to a (mm).

        The ray at fan angle gamma meets the plane of depth t at ``t tan(gamma)``;
        neighbours are farthest apart at the fan's edge.
        """
        g = self.gammas
        return float(np.max(np.diff(depth * np.tan(g))))
