"""Predicted coverage and uncertainty of a point-laser plan and a line-scan plan, side by side.

What is predicted (``docs/line-scanner.md``, section 8), for each sensor from
its planned measurements alone (no simulation draw):

* **coverage**: the share of the density cells of the flanks' evaluation
  areas (:class:`gearsight.planning.sweeps.DensityRule`, the line scanner's
  rule: 0.1 mm of involute arc x 0.5 mm of z over L_alpha x L_beta) that hold
  a measured point, and the number of measured points;
* **per point**: the transverse-deviation error of a point whose range along
  its beam or ray is off by epsilon is ``-epsilon cos(alpha) / cos(psi_b)``
  (:func:`gearsight.metrology.simulate.predicted_plan_error`). With the
  probe error model (:class:`gearsight.metrology.simulate.ProbeErrorModel`,
  each point at its own incidence alpha, phi and standoff deviation) that
  gives the RMS noise and the RMS bias of the points. The line scanner adds
  its line offset (:class:`gearsight.metrology.line_scan.LineNoise`) in
  quadrature to each point's noise;
* **profile slope**: the standard uncertainty u(f_Halpha) of the profile
  slope deviation of one trace, ``f_Halpha = L_alpha b`` with b the slope of
  the weighted least-squares line of the transverse deviations against roll
  length, from the noise alone (the bias is systematic and left out), as the
  linear estimate of :mod:`gearsight.metrology.uncertainty`. A point-laser
  trace is one planned profile (its points in one section); a line-scan
  trace is one stripe line's points within L_alpha. The line offset is
  common to every point of a line and moves the line's deviations rigidly,
  so it does not enter a line's slope. The expanded U is k u at 95 %.

Lengths in mm unless a key says um; angles in rad inside, degrees in the record.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight.geometry.gear import Gear
from gearsight.metrology.deviations import UM
from gearsight.metrology.line_scan import LineNoise
from gearsight.metrology.simulate import ProbeErrorModel, planned_point_errors
from gearsight.metrology.uncertainty import COVERAGE, Linear, combine_arrays, t_factor
from gearsight.planning.sweeps import DensityRule, EvaluationArea, covered_cells
from gearsight.sight.stripe import StripeMeasure

#: Fewest points of a trace for its slope to count.
MIN_TRACE_POINTS = 3


def slope_uncertainty(roll_length: NDArray, sigma: NDArray, l_alpha: float) -> Linear:
    """Standard uncertainty of ``f_Halpha = L_alpha b``, b the weighted least-squares slope.

    Parameters
    ----------
    roll_length : ndarray, shape (m,)
        Roll lengths L of the trace's points (mm).
    sigma : ndarray, shape (m,)
        Standard deviations of their transverse deviations (mm), independent.
    l_alpha : float
        The profile evaluation length (mm).

    Returns
    -------
    Linear
        ``value`` 0 (noise only), ``u`` the standard uncertainty, dof inf.
        The weights are ``L_alpha w_i (L_i - Lbar) / sum w (L - Lbar)^2`` with
        ``w = 1 / sigma^2`` and Lbar the weighted mean, so
        ``u^2 = L_alpha^2 / sum w (L - Lbar)^2``.
    """
    x = np.asarray(roll_length, dtype=float)
    s = np.asarray(sigma, dtype=float)
    w = 1.0 / (s * s)
    xc = x - np.sum(w * x) / np.sum(w)
    coef = l_alpha * w * xc / np.sum(w * xc * xc)
    return combine_arrays(coef, np.zeros_like(x), s, np.full(x.shape, np.inf))


def _summary(u: list[float], sig: NDArray, bias: NDArray) -> dict[str, Any]:
    k = t_factor(math.inf, COVERAGE)
    u_arr = np.asarray(u)
    return {
        "rms_noise_um": float(np.sqrt(np.mean(sig**2)) / UM),
        "rms_bias_um": float(np.sqrt(np.mean(bias**2)) / UM),
        "traces": int(u_arr.size),
        "u_f_Halpha_median_um": float(np.median(u_arr) / UM) if u_arr.size else None,
        "u_f_Halpha_max_um": float(np.max(u_arr) / UM) if u_arr.size else None,
        "U95_f_Halpha_median_um": float(k * np.median(u_arr) / UM) if u_arr.size else None,
        "k": k,
    }


def point_plan_prediction(
    doc: dict[str, Any],
    gear: Gear,
    area: EvaluationArea,
    rule: DensityRule,
    model: ProbeErrorModel,
) -> dict[str, Any]:
    """Coverage and predicted errors of a point-laser plan document (module docstring).

    Every planned point counts as measured (the plan's unreachable points
    are not in its setups); it sits at the standoff (no standoff deviation).
    """
    pm, _, _, _, sig, bias = planned_point_errors(doc, gear, model)
    rb = gear.base_radius
    length = rb * pm.roll
    l_alpha = area.roll_length[1] - area.roll_length[0]
    cells, u = [], []
    flanks = sorted({(int(t), int(f)) for t, f in zip(pm.tooth, pm.flank, strict=True)})
    for t, f in flanks:
        on = (pm.tooth == t) & (pm.flank == f)
        cells.append(covered_cells(length[on], pm.z[on], rb, area, rule))
        for sec in np.unique(pm.section[on]):
            tr = on & (pm.section == sec)
            tr &= (length >= area.roll_length[0]) & (length <= area.roll_length[1])
            if tr.sum() >= MIN_TRACE_POINTS:
                u.append(slope_uncertainty(length[tr], sig[tr], l_alpha).u)
    out = {
        "points": len(pm),
        "flanks": len(flanks),
        "coverage": float(np.mean([c.mean() for c in cells])) if cells else 0.0,
        "cells_per_flank": int(cells[0].size) if cells else 0,
    }
    out.update(_summary(u, sig, bias))
    return out


def line_plan_prediction(
    gear: Gear,
    measures: list[StripeMeasure],
    standoff: float,
    depth_of_field: float,
    triangulation_angle: float,
    area: EvaluationArea,
    rule: DensityRule,
    noise: LineNoise,
) -> dict[str, Any]:
    """Coverage and predicted errors of measured sweeps, one :class:`StripeMeasure` per flank.

    Each measure holds every line of the sweeps of one flank; a point counts
    where the stripe windows measure it (``measured``). Its standoff
    deviation is its depth less the standoff.
    """
    model = noise.probe or ProbeErrorModel(sigma0=0.0, specular_bias=0.0, range_sigma=0.0)
    m = model.for_probe(triangulation_angle, depth_of_field)
    rb = gear.base_radius
    l_alpha = area.roll_length[1] - area.roll_length[0]
    cos_b = math.cos(gear.base_helix_angle)
    cells, u, sig_all, bias_all, points = [], [], [], [], 0
    for ms in measures:
        ok = ms.measured
        points += int(ok.sum())
        length = rb * ms.roll
        cells.append(covered_cells(length[ok], ms.z[ok], rb, area, rule))
        ds = ms.depth - standoff
        scale = np.cos(ms.alpha) / cos_b
        sig = m.sigma(ms.alpha, ms.phi, ds) * scale
        bias = m.bias(ms.alpha, ms.phi, ds) * scale
        line = noise.line_sigma * scale
        sig_all.append(np.sqrt(sig[ok] ** 2 + line[ok] ** 2))
        bias_all.append(bias[ok])
        in_l = ok & (length >= area.roll_length[0]) & (length <= area.roll_length[1])
        for p in range(ok.shape[0]):
            if in_l[p].sum() >= MIN_TRACE_POINTS:
                # the line offset moves the line rigidly: not in its slope
                u.append(slope_uncertainty(length[p, in_l[p]], sig[p, in_l[p]], l_alpha).u)
    out = {
        "points": points,
        "flanks": len(measures),
        "coverage": float(np.mean([c.mean() for c in cells])) if cells else 0.0,
        "cells_per_flank": int(cells[0].size) if cells else 0,
    }
    out.update(
        _summary(
            u,
            np.concatenate(sig_all) if sig_all else np.zeros(0),
            np.concatenate(bias_all) if bias_all else np.zeros(0),
        )
    )
    return out
