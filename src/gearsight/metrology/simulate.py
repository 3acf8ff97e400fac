"""Simulated PLT measurements of a gear with known deviations.

For each measurement of a plan (``docs/formats.md``, plan file), the laser
beam leaves ``probe_position`` along ``probe_direction`` a (machine frame, at
the measurement's table angle omega). :func:`beam_intersections` finds where
it meets the *deviated* flank (:mod:`gearsight.metrology.deviations`), by a root search
along the beam that starts at the planned (nominal) point. The probe then
reports that point moved along the beam by a range error drawn from the
:class:`ProbeErrorModel`. Everything is vectorised; the random numbers come
from one seeded generator in plan order, so a run is reproducible.

The model of the probe's range error along the beam (``docs/evaluation.md``)::

    sigma(alpha, ds) = sqrt((sigma_0 / cos(alpha)^k)^2 + (sigma_r u)^2)
    bias(alpha, phi, ds) = B_s exp(-((alpha - alpha_s)/w_alpha)^2 / 2 - (phi/w_phi)^2 / 2)
                           + b_r u,                u = ds / (measuring range / 2)

alpha and phi the orientation angles (eqs 32-35), ds the standoff deviation,
``alpha_s = theta / 2`` the specular incidence (section 6). Lengths in mm,
angles in rad.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gearsight.errors import InputError
from gearsight.geometry.flank import FLANK_SIGNS, flank_surface
from gearsight.geometry.frames import rotate_z
from gearsight.geometry.gear import Gear
from gearsight.metrology.deviations import (
    UM,
    GearDeviations,
    flank_deviation,
    transverse_coordinates,
)
from gearsight.sight.probe import orientation_angles

#: Incidence above which the error model is clamped (rad); the probe is blind beyond it.
MAX_MODEL_INCIDENCE = math.radians(85.0)


@dataclass(frozen=True)
class ProbeErrorModel:
    """Range error of a PLT probe along its beam as a function of the pose.

    Attributes
    ----------
    sigma0 : float
        Standard deviation of the range noise at normal incidence (mm).
    incidence_exponent : float
        k in ``sigma_0 / cos(alpha)^k``: the growth of the noise with incidence
        (the spot stretches as 1 / cos(alpha), and speckle grows with it).
    specular_bias : float
        B_s: the range bias at the specular pose (mm). Near ``alpha = theta/2``,
        ``phi = 0`` the mirror reflection of the beam enters the receiver
        (forbidden region 3 of section 6) and drags the spot centroid.
    specular_alpha : float or None
        alpha_s, the incidence of the bias peak (rad); None means theta / 2.
    specular_alpha_width, specular_phi_width : float
        w_alpha, w_phi: Gaussian widths of the bias peak (rad).
    range_sigma : float
        sigma_r: noise added in quadrature at the ends of the measuring range,
        growing linearly with the standoff deviation (mm).
    range_bias : float
        b_r: linearity error at the end of the range (mm), linear in the
        standoff deviation.
    triangulation_angle : float
        theta of the probe (rad); from the plan's probe.
    half_range : float
        Half the measuring range (mm); from the plan's probe.
    """

    sigma0: float = 1.0 * UM
    incidence_exponent: float = 2.0
    specular_bias: float = 5.0 * UM
    specular_alpha: float | None = None
    specular_alpha_width: float = math.radians(3.0)
    specular_phi_width: float = math.radians(10.0)
    range_sigma: float = 1.0 * UM
    range_bias: float = 1.0 * UM
    triangulation_angle: float = math.radians(20.0)
    half_range: float = 5.0

    @property
    def alpha_specular(self) -> float:
        """alpha_s (rad): the given value, or theta / 2."""
        if self.specular_alpha is None:
            return 0.5 * self.triangulation_angle
        return self.specular_alpha

    def sigma(self, alpha: ArrayLike, phi: ArrayLike, ds: ArrayLike) -> NDArray[np.float64]:
        """Standard deviation of the range error along the beam (mm)."""
        a = np.minimum(np.abs(np.asarray(alpha, dtype=float)), MAX_MODEL_INCIDENCE)
        u = np.asarray(ds, dtype=float) / self.half_range
        s0 = self.sigma0 / np.cos(a) ** self.incidence_exponent
        out = np.sqrt(s0 * s0 + (self.range_sigma * u) ** 2)
        return out * np.ones(np.broadcast(a, np.asarray(phi)).shape)

    def bias(self, alpha: ArrayLike, phi: ArrayLike, ds: ArrayLike) -> NDArray[np.float64]:
        """Mean range error along the beam (mm), > 0 reads too far."""
        a = np.asarray(alpha, dtype=float)
        p = np.asarray(phi, dtype=float)
        u = np.asarray(ds, dtype=float) / self.half_range
        peak = np.exp(
            -0.5 * ((a - self.alpha_specular) / self.specular_alpha_width) ** 2
            - 0.5 * (p / self.specular_phi_width) ** 2
        )
        return self.specular_bias * peak + self.range_bias * u

    def for_probe(self, triangulation_angle: float, measuring_range: float) -> ProbeErrorModel:
        """The same model with the probe's theta and measuring range filled in."""
        return dataclasses.replace(
            self, triangulation_angle=triangulation_angle, half_range=0.5 * measuring_range
        )


@dataclass(frozen=True)
class PlannedMeasurements:
    """The measurements of a plan document, flattened in plan order.

    Attributes
    ----------
    setup, index : ndarray of int
        Setup number and head index of each measurement.
    A_deg, B_deg : ndarray
        Head angles (deg); NaN for explicit (a, o) positions.
    a, o : ndarray, shape (n, 3)
        Approach and orientation vectors (machine frame).
    table_angle : ndarray
        omega of each measurement (rad).
    point, tooth, flank, section : ndarray of int
        Planned point id, tooth, Gamma (+1/-1) and section.
    z, roll : ndarray
        Planned (nominal) flank point (mm, rad).
    probe_position : ndarray, shape (n, 3)
        Laser exit of each measurement (machine frame at its table angle, mm).
    standoff, measuring_range, triangulation_angle : float
        Of the plan's probe (mm, mm, rad).
    """

    setup: NDArray[np.int64]
    index: NDArray[np.int64]
    A_deg: NDArray[np.float64]
    B_deg: NDArray[np.float64]
    a: NDArray[np.float64]
    o: NDArray[np.float64]
    table_angle: NDArray[np.float64]
    point: NDArray[np.int64]
    tooth: NDArray[np.int64]
    flank: NDArray[np.int64]
    section: NDArray[np.int64]
    z: NDArray[np.float64]
    roll: NDArray[np.float64]
    probe_position: NDArray[np.float64]
    standoff: float
    measuring_range: float
    triangulation_angle: float

    def __len__(self) -> int:
        return int(self.point.shape[0])


def planned_measurements(doc: dict[str, Any]) -> PlannedMeasurements:
    """Flatten the measurements of a (validated) plan document."""
    cols: dict[str, list] = {
        k: [] for k in ("setup index A B a o omega point tooth flank section z roll probe".split())
    }
    for s in doc["setups"]:
        h = s["head"]
        for m in s["measurements"]:
            cols["setup"].append(s["setup"])
            cols["index"].append(h["index"])
            cols["A"].append(math.nan if h["A_deg"] is None else h["A_deg"])
            cols["B"].append(math.nan if h["B_deg"] is None else h["B_deg"])
            cols["a"].append(m["probe_direction"])
            cols["o"].append(h["o"])
            cols["omega"].append(m.get("table_angle", s["table_angle"]))
            cols["point"].append(m["point"])
            cols["tooth"].append(m["tooth"])
            cols["flank"].append(FLANK_SIGNS[m["flank"]])
            cols["section"].append(m["section"])
            cols["z"].append(m["z"])
            cols["roll"].append(m["roll"])
            cols["probe"].append(m["probe_position"])
    if not cols["point"]:
        raise InputError("setups", "the plan has no measurements to simulate")
    pp = doc["probe"]["parameters"]
    vec = lambda k: np.asarray(cols[k], dtype=float).reshape(-1, 3)  # noqa: E731
    ivec = lambda k: np.asarray(cols[k], dtype=np.int64)  # noqa: E731
    a = vec("a")
    return PlannedMeasurements(
        setup=ivec("setup"),
        index=ivec("index"),
        A_deg=np.asarray(cols["A"], dtype=float),
        B_deg=np.asarray(cols["B"], dtype=float),
        a=a / np.linalg.norm(a, axis=1, keepdims=True),
        o=vec("o"),
        table_angle=np.asarray(cols["omega"], dtype=float),
        point=ivec("point"),
        tooth=ivec("tooth"),
        flank=ivec("flank"),
        section=ivec("section"),
        z=np.asarray(cols["z"], dtype=float),
        roll=np.asarray(cols["roll"], dtype=float),
        probe_position=vec("probe"),
        standoff=float(pp["standoff_mm"]),
        measuring_range=float(pp["measuring_range_mm"]),
        triangulation_angle=float(pp["triangulation_angle"]),
    )


# ---------------------------------------------------------------------------
# beam and deviated flank


@dataclass(frozen=True)
class Intersections:
    """Where each beam meets the deviated flank (no probe error).

    Attributes
    ----------
    distance : ndarray
        Distance t along the beam from the laser exit (mm).
    position : ndarray, shape (n, 3)
        The intersection in the machine frame at the table angle (mm).
    roll, z : ndarray
        Foot (beta_0, z_0) of the point on the ideal flank along ``n_T`` (rad, mm).
    deviation : ndarray
        The transverse deviation delta there (mm): the true value.
    alpha, phi : ndarray
        Orientation angles of the beam to the flank (rad), with the ideal
        flank's normal at the foot (the deviated normal differs by the
        deviation's slope, about 1e-3 rad).
    iterations : int
        Secant steps taken.
    """

    distance: NDArray[np.float64]
    position: NDArray[np.float64]
    roll: NDArray[np.float64]
    z: NDArray[np.float64]
    deviation: NDArray[np.float64]
    alpha: NDArray[np.float64]
    phi: NDArray[np.float64]
    iterations: int


def beam_intersections(
    gear: Gear, dev: GearDeviations, pm: PlannedMeasurements, tol: float = 1e-12
) -> Intersections:
    """Intersect every beam with the deviated flank of its planned tooth.

    Along the beam ``x(t) = R_z(-omega) (P_0 + t a)`` (gear frame) the
    residual ``g(t) = f(x(t)) - delta(beta_0(t), z_0(t))`` vanishes on the
    deviated flank: ``f`` is the exact transverse offset of
    :func:`gearsight.metrology.deviations.transverse_coordinates` and ``delta`` the
    model of :func:`gearsight.metrology.deviations.flank_deviation` at the foot. The
    secant method starts at the planned standoff (the nominal point) and the
    slope ``dg/dt ~ (n . a) / cos(psi_b)``.

    Raises
    ------
    InputError
        If a beam does not meet its flank within the measuring range (the
        deviations are too large for the plan).
    """
    a_g = rotate_z(pm.a, -pm.table_angle)
    p0_g = rotate_z(pm.probe_position, -pm.table_angle)
    cb = math.cos(gear.base_helix_angle)

    def residual(t: NDArray, idx: Any = slice(None)) -> tuple[NDArray, Any]:
        x = p0_g[idx] + t[:, None] * a_g[idx]
        tc = transverse_coordinates(gear, pm.flank[idx], x, tooth=pm.tooth[idx])
        d = flank_deviation(dev, gear, pm.tooth[idx], pm.flank[idx], tc.roll, tc.z)
        return tc.offset - d, tc

    n_nom = flank_surface(gear, pm.tooth, pm.flank, pm.z, pm.roll).normal
    slope0 = np.sum(n_nom * a_g, axis=1) / cb
    t1, it = secant_roots(
        lambda t: residual(t)[0], np.full(len(pm), pm.standoff), slope0, tol, dt_min=1e-9
    )
    g1, _ = residual(t1)
    for j in np.nonzero(~np.isfinite(t1) | (np.abs(g1) > 1e-9))[0]:
        # near the base circle the roll grows like sqrt(t) and the secant can stall:
        # bracket the root on the measuring range and solve it on the bracket
        t1[j] = _bracketed_root(
            lambda t, j=j: residual(np.asarray(t, dtype=float), np.full(np.size(t), j)),
            float(pm.standoff),
            0.5 * float(pm.measuring_range),
            tol,
        )
    g1, tc = residual(t1)
    for bad, why in (
        (
            tc.below_base,
            "below the base circle, where the involute starts (the profile starts "
            "too close to the base circle for a beam this oblique)",
        ),
        (~np.isfinite(t1) | (np.abs(g1) > 1e-9), "nowhere (the root search failed)"),
        (np.abs(t1 - pm.standoff) > 0.5 * pm.measuring_range, "outside the measuring range"),
    ):
        if np.any(bad):
            j = int(np.nonzero(bad)[0][0])
            raise InputError(
                "deviations",
                f"the beam of plan point {int(pm.point[j])} (tooth {int(pm.tooth[j])}, roll "
                f"{pm.roll[j]:.6g} rad) meets its deviated flank {why}",
            )
    delta = flank_deviation(dev, gear, pm.tooth, pm.flank, tc.roll, tc.z)
    pos_m = pm.probe_position + t1[:, None] * pm.a
    n_m = rotate_z(flank_surface(gear, pm.tooth, pm.flank, tc.z, tc.roll).normal, pm.table_angle)
    alpha, phi = orientation_angles(n_m, pm.a, pm.o)
    return Intersections(t1, pos_m, tc.roll, tc.z, delta, alpha, phi, it)


def secant_roots(
    residual: Callable[[NDArray], NDArray],
    t0: NDArray,
    slope0: NDArray,
    tol: float,
    dt_min: float,
    max_steps: int = 60,
) -> tuple[NDArray, int]:
    """Roots of a residual along rays by the secant method, vectorised (mm).

    The beam of :func:`beam_intersections` and the rays of a line scan
    (:func:`gearsight.metrology.line_scan.deviated_ray_hits`) solve the same
    equation, ``g(t) = f(x(t)) - delta(beta_0(t), z_0(t)) = 0`` along
    ``x(t) = E + t d`` (module docstring); this is their common root search.
    The first step uses ``slope0 = (n . d) / cos(psi_b)``; later steps the
    secant slope where it is trustworthy (``|dt| > dt_min`` and within a
    factor 2 of ``slope0``), else the last good slope. A ray stops when its
    step falls below ``tol``.

    Parameters
    ----------
    residual : callable
        ``g(t)`` for all rays at once, shape (n,) to (n,).
    t0, slope0 : ndarray, shape (n,)
        Start and first slope.
    tol, dt_min : float
        Step tolerance and the least ``|dt|`` a secant slope is taken from (mm).

    Returns
    -------
    t : ndarray, shape (n,)
    iterations : int
    """
    slope = slope0.copy()
    t_prev = np.asarray(t0, dtype=float)
    g_prev = residual(t_prev)
    t1 = t_prev - g_prev / slope
    active = np.ones(t_prev.shape, dtype=bool)
    it = 0
    while it < max_steps:
        it += 1
        g1 = residual(t1)
        dt = t1 - t_prev
        with np.errstate(divide="ignore", invalid="ignore"):
            sec = (g1 - g_prev) / dt
        # the secant slope where it is trustworthy, else the chord slope (n . a) / cos(psi_b)
        ok = (np.abs(dt) > dt_min) & np.isfinite(sec) & (sec / slope0 > 0.5) & (sec / slope0 < 2)
        slope = np.where(ok, sec, slope)
        step = np.where(active, g1 / slope, 0.0)
        t_prev, g_prev = t1, g1
        t1 = t1 - step
        active &= np.abs(step) >= tol
        if not np.any(active):
            break
    return t1, it


def _bracketed_root(residual, t0: float, half_range: float, tol: float) -> float:
    """The root of ``residual`` nearest ``t0`` on ``[t0 - half_range, t0 + half_range]`` (mm).

    ``residual(t)`` takes an array of beam parameters and returns the residuals
    and the transverse coordinates; samples below the base circle are not
    brackets. Returns NaN when no sign change is found (reported by the caller).
    """
    from scipy.optimize import brentq

    t = t0 + np.linspace(-half_range, half_range, 2001)
    g, tc = residual(t)
    ok = np.isfinite(g) & ~tc.below_base
    change = np.nonzero(ok[:-1] & ok[1:] & (np.sign(g[:-1]) != np.sign(g[1:])))[0]
    if change.size == 0:
        return math.nan
    k = int(change[np.argmin(np.abs(t[change] - t0))])
    return float(brentq(lambda x: float(residual(np.array([x]))[0][0]), t[k], t[k + 1], xtol=tol))


@dataclass(frozen=True)
class Simulation:
    """Simulated measurements: what the probe reports, plus the truth.

    Attributes
    ----------
    planned : PlannedMeasurements
    exact : Intersections
        The beam's intersections with the deviated flank.
    range_error : ndarray
        Range error added along the beam (mm), > 0 reads too far.
    position : ndarray, shape (n, 3)
        Reported points, machine frame (mm).
    """

    planned: PlannedMeasurements
    exact: Intersections
    range_error: NDArray[np.float64]
    position: NDArray[np.float64]

    def records(self) -> list[dict[str, Any]]:
        """One dict per measurement, keyed by :data:`gearsight.io.measured.SIMULATED_COLUMNS`."""
        from gearsight.geometry.flank import FLANK_NAMES

        pm, ex = self.planned, self.exact
        out = []
        for j in range(len(pm)):
            out.append(
                {
                    "setup": int(pm.setup[j]),
                    "index": int(pm.index[j]),
                    "A_deg": pm.A_deg[j],
                    "B_deg": pm.B_deg[j],
                    "ax": pm.a[j, 0],
                    "ay": pm.a[j, 1],
                    "az": pm.a[j, 2],
                    "ox": pm.o[j, 0],
                    "oy": pm.o[j, 1],
                    "oz": pm.o[j, 2],
                    "table_angle": pm.table_angle[j],
                    "point": int(pm.point[j]),
                    "tooth": int(pm.tooth[j]),
                    "flank": FLANK_NAMES[int(pm.flank[j])],
                    "section": int(pm.section[j]),
                    "x": self.position[j, 0],
                    "y": self.position[j, 1],
                    "z": self.position[j, 2],
                    "alpha": ex.alpha[j],
                    "phi": ex.phi[j],
                    "standoff_error": ex.distance[j] - pm.standoff,
                    "range_error": self.range_error[j],
                    "true_deviation": ex.deviation[j],
                }
            )
        return out


def probe_errors(
    ex: Intersections, pm: PlannedMeasurements, model: ProbeErrorModel | None, seed: int
) -> NDArray[np.float64]:
    """Range errors along the beam (mm): ``bias + sigma Z``, Z ~ N(0, 1) in plan order."""
    if model is None:
        return np.zeros(len(pm))
    m = model.for_probe(pm.triangulation_angle, pm.measuring_range)
    ds = ex.distance - pm.standoff
    z = np.random.default_rng(seed).standard_normal(len(pm))
    return range_errors(m, ex.alpha, ex.phi, ds, z)


def range_errors(
    model: ProbeErrorModel, alpha: ArrayLike, phi: ArrayLike, ds: ArrayLike, z: ArrayLike
) -> NDArray[np.float64]:
    """Range errors along the beam (mm), ``bias(alpha, phi, ds) + sigma(alpha, phi, ds) Z``.

    Parameters
    ----------
    model : ProbeErrorModel
        With the probe's theta and measuring range (:meth:`ProbeErrorModel.for_probe`).
    alpha, phi : array_like
        Orientation of the beam (or stripe ray) to the surface (rad), eqs 32-35.
    ds : array_like
        Standoff deviation (mm).
    z : array_like
        Standard normal draws, one per point.
    """
    return model.bias(alpha, phi, ds) + model.sigma(alpha, phi, ds) * np.asarray(z, dtype=float)


def simulate(
    doc: dict[str, Any],
    gear: Gear,
    dev: GearDeviations,
    model: ProbeErrorModel | None = None,
    seed: int = 0,
    exact: Intersections | None = None,
    planned: PlannedMeasurements | None = None,
) -> Simulation:
    """Simulate the measurements of a plan on a gear with known deviations.

    Parameters
    ----------
    doc : dict
        A plan document (``gearsight.io.plan_in.load_plan``).
    gear : Gear
        The planned gear (``gearsight.io.plan_in.gear_from_plan``).
    dev : GearDeviations
    model : ProbeErrorModel, optional
        The probe's error model; None simulates an error-free probe.
    seed : int
        Seed of the random generator (``numpy.random.default_rng``).
    exact : Intersections, optional
        Reuse intersections already computed for the same plan and deviations
        (Monte Carlo runs differ only in the probe error).
    planned : PlannedMeasurements, optional
        Reuse the flattened plan (``planned_measurements(doc)``).

    Returns
    -------
    Simulation
    """
    pm = planned if planned is not None else planned_measurements(doc)
    ex = exact if exact is not None else beam_intersections(gear, dev, pm)
    err = probe_errors(ex, pm, model, seed)
    if model is not None:
        over = np.abs(ex.distance + err - pm.standoff) > 0.5 * pm.measuring_range
        if np.any(over):
            j = int(np.nonzero(over)[0][0])
            raise InputError(
                "probe_error",
                f"plan point {int(pm.point[j])} reads outside the measuring range",
            )
    pos = pm.probe_position + (ex.distance + err)[:, None] * pm.a
    return Simulation(pm, ex, err, pos)


# ---------------------------------------------------------------------------
# what a plan is expected to deliver under the model


def planned_point_errors(doc: dict[str, Any], gear: Gear, model: ProbeErrorModel):
    """The planned points' incidence and transverse-deviation error under a probe error model.

    A range error epsilon along the beam moves the measured transverse
    deviation by ``-epsilon cos(alpha) / cos(psi_b)``; every point at the
    standoff (no standoff deviation).

    Returns
    -------
    pm : PlannedMeasurements
        The plan's measurements, shape (n,) each.
    m : ProbeErrorModel
        The model for the plan's probe.
    alpha, phi : ndarray, shape (n,)
        Incidence and triangulation-plane angle (rad).
    sigma, bias : ndarray, shape (n,)
        Standard deviation and bias of the transverse deviation (mm).
    """
    pm = planned_measurements(doc)
    m = model.for_probe(pm.triangulation_angle, pm.measuring_range)
    n_m = rotate_z(flank_surface(gear, pm.tooth, pm.flank, pm.z, pm.roll).normal, pm.table_angle)
    alpha, phi = orientation_angles(n_m, pm.a, pm.o)
    scale = np.cos(alpha) / math.cos(gear.base_helix_angle)
    return pm, m, alpha, phi, m.sigma(alpha, phi, 0.0) * scale, m.bias(alpha, phi, 0.0) * scale


def predicted_plan_error(
    doc: dict[str, Any], gear: Gear, model: ProbeErrorModel
) -> dict[str, float]:
    """Expected error of a plan's points under a probe error model.

    A range error epsilon along the beam moves the measured transverse
    deviation by ``-epsilon cos(alpha) / cos(psi_b)`` (the beam meets the
    flank at incidence alpha; ``n . n_T = cos(psi_b)``). Evaluated at the
    planned poses with no standoff deviation.

    Returns
    -------
    dict
        ``mean_alpha_deg``, ``max_alpha_deg``; ``rms_sigma_um`` and
        ``rms_bias_um`` of the transverse deviation error; ``rms_total_um``
        (their root sum of squares); ``specular_share``: the share of points
        whose bias exceeds 10 % of B_s.
    """
    pm, m, alpha, phi, sig, bias = planned_point_errors(doc, gear, model)
    peak = np.abs(m.bias(alpha, phi, 0.0))
    return {
        "points": len(pm),
        "mean_alpha_deg": float(np.degrees(alpha).mean()),
        "max_alpha_deg": float(np.degrees(alpha).max()),
        "rms_sigma_um": float(np.sqrt(np.mean(sig**2)) / UM),
        "rms_bias_um": float(np.sqrt(np.mean(bias**2)) / UM),
        "rms_total_um": float(np.sqrt(np.mean(sig**2 + bias**2)) / UM),
        "specular_share": float(np.mean(peak > 0.1 * abs(m.specular_bias)))
        if m.specular_bias
        else 0.0,
    }


# ---------------------------------------------------------------------------
# profile and helix traces without a plan


def trace_records(
    gear: Gear,
    dev: GearDeviations,
    teeth: ArrayLike,
    profile_z: ArrayLike = (),
    profile_roll: ArrayLike = (),
    helix_roll: ArrayLike = (),
    helix_z: ArrayLike = (),
    noise: float = 0.0,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Points of profile (transverse) and helix (axial) traces on the deviated flanks.

    A contact or scanning measurement of the flanks, without a plan: each
    point lies on the deviated flank
    (:func:`gearsight.metrology.deviations.deviated_flank_point`), moved along
    ``n_T`` by Gaussian noise of standard deviation ``noise`` (mm) when given,
    at table angle 0. Both flanks of every listed tooth get:

    * a profile trace in each plane ``z`` of ``profile_z``, at the roll angles
      ``profile_roll`` (rad), and
    * a helix trace at each roll angle of ``helix_roll`` (rad), at the axial
      positions ``helix_z`` (mm).

    Spacings may be uneven. The records carry the columns of the
    measured-points CSV that apply (``gearsight.io.measured.simulated_csv``):
    ``point``, ``tooth``, ``flank``, ``section`` (the profile plane's index, or
    -1 on a helix trace), ``x, y, z``, ``table_angle`` and ``true_deviation``
    (mm, along ``n_T``).
    """
    from gearsight.geometry.flank import FLANK_NAMES
    from gearsight.metrology.deviations import base_tangent, deviated_flank_point

    teeth = np.atleast_1d(np.asarray(teeth, dtype=np.int64))
    pz, pr = np.asarray(profile_z, dtype=float), np.asarray(profile_roll, dtype=float)
    hr, hz = np.asarray(helix_roll, dtype=float), np.asarray(helix_z, dtype=float)
    rows: list[tuple[int, int, int, NDArray, NDArray]] = []
    for k in teeth.tolist():
        for g in (1, -1):
            for s, z in enumerate(pz.tolist()):
                rows.append((k, g, s, np.full(pr.size, z), pr))
            for roll in hr.tolist():
                rows.append((k, g, -1, hz, np.full(hz.size, roll)))
    rng = np.random.default_rng(seed)
    out: list[dict[str, Any]] = []
    for k, g, s, z, roll in rows:
        if z.size == 0:
            continue
        p = deviated_flank_point(dev, gear, k, g, z, roll)
        delta = flank_deviation(dev, gear, k, g, roll, z)
        if noise:
            e = rng.normal(0.0, noise, z.size)
            p = p + e[:, None] * base_tangent(gear, k, g, z, roll)
            delta = delta + e
        for j in range(z.size):
            out.append(
                {
                    "point": len(out),
                    "tooth": k,
                    "flank": FLANK_NAMES[g],
                    "section": s,
                    "x": p[j, 0],
                    "y": p[j, 1],
                    "z": p[j, 2],
                    "table_angle": 0.0,
                    "true_deviation": delta[j],
                }
            )
    return out
