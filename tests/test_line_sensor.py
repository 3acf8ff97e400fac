"""The laser line scanner's sensor model and its strict reader (issue 17, step 1).

The model (``sight/line_sensor.py``) is checked against closed forms: rays
unit and normal to o, the middle ray on the sensor axis, stripe lengths
``2 t tan(fan/2)``, the camera ray of the middle point along ``C_o o - a``.
Bad sensor files go through the CLI with the pattern of ``test_bad_input.py``:
one line ``gearsight: error: FIELD: REASON``, exit 2, no output file.
"""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

from assertions import assert_angles_close, assert_positions_close, assert_unit
from conftest import TABLE1
from gearsight.errors import InputError
from gearsight.io.files import load_probe, load_sensor, parse_sensor, presets
from gearsight.io.schema import load_toml_bytes
from gearsight.sight import line_sensor as ls
from gearsight.sight.probe import Probe
from test_bad_input import FIG_HEAD, apply, assert_input_error, write

LINE = "typical-line-scanner"
GOOD_LINE = (
    resources.files("gearsight").joinpath("data", "probes", f"{LINE}.toml").read_text("utf-8")
)


def _frame(seed: int, n: int = 50):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    t = rng.normal(size=(n, 3))
    o = t - np.sum(t * a, axis=1, keepdims=True) * a
    o /= np.linalg.norm(o, axis=1, keepdims=True)
    return a, o


def test_preset_is_a_line_sensor_with_the_documented_values():
    s = load_sensor(LINE)
    assert isinstance(s, ls.LineSensor)
    assert LINE in presets("probe")
    assert s.standoff == 60.0 and s.depth_of_field == 20.0
    assert s.points_per_line == 800 and s.line_rate == 100.0
    assert_angles_close(s.fan_angle, math.radians(24.0), periodic=False)
    near, mid, far = s.stripe_lengths()
    k = 2 * math.tan(math.radians(12.0))
    assert_positions_close(np.array([near, mid, far]), k * np.array([50.0, 60.0, 70.0]))
    assert "assumed" in GOOD_LINE and "assumed" in s.source
    # the point laser stays the default, and load_probe gives the line file's point part
    assert isinstance(load_sensor("typical-plt"), Probe)
    assert load_probe(LINE) == s.probe


def test_rays_are_unit_in_the_fan_plane_and_symmetric():
    a, o = _frame(1)
    g = ls.fan_angles(math.radians(30.0), 7)
    assert_angles_close(g, np.radians(np.linspace(-15, 15, 7)), periodic=False)
    d = ls.emitter_rays(a, o, g)
    assert d.shape == (50, 7, 3)
    assert_unit(d)
    assert np.max(np.abs(np.sum(d * o[:, None, :], axis=-1))) < 1e-12
    assert_positions_close(d[:, 3], a)
    s = ls.stripe_direction(a, o)
    # the angle of each ray from the axis is |gamma|, towards +s for gamma > 0
    cosg = np.sum(d * a[:, None, :], axis=-1)
    sing = np.sum(d * s[:, None, :], axis=-1)
    assert_angles_close(np.arctan2(sing, cosg), np.broadcast_to(g, (50, 7)), periodic=False)


def test_depth_range_and_camera_ray():
    s = load_sensor(LINE)
    a, o = _frame(2, 5)
    e = np.array([1.0, -2.0, 3.0])
    rho_n, rho_f = ls.ray_depth_range(s.gammas, s.standoff, s.depth_of_field)
    d = ls.emitter_rays(a, o, s.gammas)
    near = e + rho_n[:, None] * d
    far = e + rho_f[:, None] * d
    assert_positions_close(ls.depth_along_axis(near, e, a[:, None, :]), np.full((5, 800), 50.0))
    assert_positions_close(ls.depth_along_axis(far, e, a[:, None, :]), np.full((5, 800), 70.0))
    cam = ls.camera_position(e, o, s.baseline)
    mid = e + s.standoff * a
    want = math.tan(s.probe.triangulation_angle) * o - a
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    assert_positions_close(ls.camera_rays(mid, cam), want)


def test_region_per_ray_is_the_point_lasers_with_the_rays_direction():
    s = load_sensor(LINE)
    a, o = _frame(3, 20)
    rng = np.random.default_rng(4)
    n = rng.normal(size=(20, 800, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d = ls.emitter_rays(a, o, s.gammas)
    oo = np.broadcast_to(o[:, None, :], d.shape)
    al, ph = ls.ray_orientation_angles(n, d, oo)
    from gearsight.sight.probe import orientation_angles_literal

    al2, ph2 = orientation_angles_literal(n, d, oo)
    assert_angles_close(al, al2)
    assert_angles_close(ph, ph2)
    assert 0 < np.mean(s.probe.region.contains(al, ph)) < 1


def test_point_spacing_is_largest_at_the_fan_edge():
    s = load_sensor(LINE)
    t = np.tan(s.gammas) * 60.0
    assert s.point_spacing(60.0) == pytest.approx(t[-1] - t[-2], rel=1e-12)
    assert s.point_spacing(60.0) > 60.0 * (t[1] - t[0]) / 60.0 - 1e-15


def test_point_file_takes_no_line_keys():
    doc = load_toml_bytes(
        (resources.files("gearsight") / "data" / "probes" / "typical-plt.toml").read_bytes()
        + b'\n[sensor]\nkind = "point"\n',
        "x",
        "probe",
    )
    assert isinstance(parse_sensor(doc), Probe)
    doc["sensor"]["points_per_line"] = 10
    with pytest.raises(InputError, match="unknown key"):
        parse_sensor(doc)


# --- bad sensor files through the CLI -----------------------------------------


def line(*edits):
    def argv(tmp):
        p = write(tmp, "probe.toml", apply(GOOD_LINE, edits))
        return ["windows", TABLE1, "--teeth", "1", "--head", FIG_HEAD, "--probe", p]

    return argv


BAD = {
    "negative-depth": (
        line(("probe", "measuring_range_mm", "-20.0")),
        "probe.measuring_range_mm",
        "positive",
    ),
    "depth-behind-emitter": (
        line(("probe", "measuring_range_mm", "120.0")),
        "probe.measuring_range_mm",
        "twice the standoff",
    ),
    "fan-180": (line(("sensor", "fan_angle_deg", "180.0")), "sensor.fan_angle_deg", "below 180"),
    "fan-200": (line(("sensor", "fan_angle_deg", "200.0")), "sensor.fan_angle_deg", "below 180"),
    "fan-zero": (line(("sensor", "fan_angle_deg", "0.0")), "sensor.fan_angle_deg", "positive"),
    "fan-text": (
        line(("sensor", "fan_angle_deg", '"wide"')),
        "sensor.fan_angle_deg",
        "must be a number",
    ),
    "fan-missing": (line(("sensor", "fan_angle_deg", None)), "sensor.fan_angle_deg", "required"),
    "zero-points": (line(("sensor", "points_per_line", "0")), "sensor.points_per_line", ">= 2"),
    "one-point": (line(("sensor", "points_per_line", "1")), "sensor.points_per_line", ">= 2"),
    "fractional-points": (
        line(("sensor", "points_per_line", "2.5")),
        "sensor.points_per_line",
        "integer",
    ),
    "too-many-points": (
        line(("sensor", "points_per_line", "10000000")),
        "sensor.points_per_line",
        "<= 100000",
    ),
    "rate-nan": (line(("sensor", "line_rate_hz", "nan")), "sensor.line_rate_hz", "finite"),
    "rate-inf": (line(("sensor", "line_rate_hz", "inf")), "sensor.line_rate_hz", "finite"),
    "rate-negative": (
        line(("sensor", "line_rate_hz", "-100.0")),
        "sensor.line_rate_hz",
        "positive",
    ),
    "unknown-sensor-key": (
        line(("sensor", "exposure_us", "50")),
        "sensor.exposure_us",
        "unknown key",
    ),
    "unknown-kind": (line(("sensor", "kind", '"area"')), "sensor.kind", "must be one of"),
    "sensor-not-a-table": (
        lambda tmp: (
            line()(tmp)[:-1]
            + [
                write(
                    tmp,
                    "probe.toml",
                    GOOD_LINE[: GOOD_LINE.index("[sensor]")].replace(
                        "[probe]\n", "sensor = 5\n[probe]\n", 1
                    ),
                )
            ]
        ),
        "sensor",
        "must be a table",
    ),
    "housing-negative-width": (
        line(("sensor.housing", "width_mm", "-60.0")),
        "sensor.housing.width_mm",
        "positive",
    ),
    "housing-switch-text": (
        line(("sensor.housing", "enabled", '"yes"')),
        "sensor.housing.enabled",
        "true or false",
    ),
    "housing-unknown-key": (
        line(("sensor.housing", "height_mm", "40.0")),
        "sensor.housing.height_mm",
        "unknown key",
    ),
    "unknown-table": (
        line(lambda t: t + "\n[camera]\npixels = 2048\n"),
        "camera",
        "unknown top-level key",
    ),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_sensor_file_is_one_line_input_error(tmp_path, name):
    argv, field, reason = BAD[name]
    outdir = tmp_path / "out"
    target = outdir / "windows.json"
    from runner import run_cli

    rc, out, err = run_cli(*argv(tmp_path), "-o", target)
    assert_input_error(rc, out, err, field, reason)
    assert not target.exists() and not outdir.exists()


def test_at_least_ten_distinct_sensor_mistakes():
    assert len({(f, r) for _, f, r in BAD.values()}) >= 10


def test_good_line_file_is_accepted(tmp_path):
    from runner import run_cli

    target = tmp_path / "out" / "windows.json"
    rc, out, err = run_cli(*line()(tmp_path), "-o", target)
    assert rc == 0, err
    assert json.loads(target.read_text(encoding="utf-8"))
