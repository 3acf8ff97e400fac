"""The predictions of the point-laser / line-scanner comparison (issue 17, step 6).

``slope_uncertainty`` is the standard uncertainty of a trace's profile slope
deviation from a weighted least-squares line: checked against the covariance
of the normal equations and against the scatter of fitted slopes of
simulated noise. The main job's record is checked in ``test_mainjob.py``.
"""

from __future__ import annotations

import math

import numpy as np

from gearsight.metrology.sensor_comparison import slope_uncertainty
from gearsight.metrology.uncertainty import Linear


def test_slope_uncertainty_is_the_normal_equations_covariance():
    rng = np.random.default_rng(3)
    for _ in range(20):
        m = int(rng.integers(3, 60))
        x = np.sort(rng.uniform(2.0, 14.0, m))
        s = rng.uniform(0.5e-3, 3e-3, m)
        l_alpha = 11.0
        got = slope_uncertainty(x, s, l_alpha)
        assert isinstance(got, Linear) and got.value == 0.0 and math.isinf(got.dof)
        design = np.stack([np.ones(m), x], axis=1)
        cov = np.linalg.inv(design.T @ (design / (s * s)[:, None]))
        assert abs(got.u - l_alpha * math.sqrt(cov[1, 1])) < 1e-12 * got.u


def test_slope_uncertainty_matches_the_scatter_of_fitted_slopes():
    rng = np.random.default_rng(5)
    x = np.linspace(3.0, 13.0, 40)
    s = 1e-3 * (1.0 + 0.5 * np.sin(x))
    u = slope_uncertainty(x, s, 10.0).u
    runs = 4000
    y = s * rng.standard_normal((runs, x.size))
    w = 1.0 / s**2
    xc = x - np.sum(w * x) / np.sum(w)
    slopes = 10.0 * (y * w * xc).sum(axis=1) / np.sum(w * xc * xc)
    # the sample standard deviation of 4000 normal draws is within 5 % (about 4.5 sigma)
    assert abs(slopes.std(ddof=1) / u - 1.0) < 0.05
    # a common offset of every point (the line scanner's line offset) leaves the slope alone
    shifted = 10.0 * ((y + 0.3e-3) * w * xc).sum(axis=1) / np.sum(w * xc * xc)
    np.testing.assert_allclose(shifted, slopes, atol=1e-15)
