"""``gearsight report`` on a line-scan plan: the 3D view of stripes and sweeps, the sweep table."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from runner import run_cli


@pytest.fixture(scope="module")
def report(line_plan, tmp_path_factory):
    _, _, plan = line_plan
    out = tmp_path_factory.mktemp("sweeprep") / "ls.html"
    rc, stdout, err = run_cli("report", plan, "-o", out)
    assert rc == 0 and stdout == "", err
    return out.read_text(encoding="utf-8"), json.loads(plan.read_text(encoding="utf-8"))


def test_the_page_has_the_view_the_totals_and_a_row_per_sweep(report):
    from gearsight.outputs.report.sweeps import SWEEP_HEADER

    text, doc = report
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert 'id="gearsight-sweeps-3d"' in text and text.count("<h2>") == 2
    assert "Line-scan plan:" in text and "http" not in text.split("<script")[0]
    for h in SWEEP_HEADER:
        assert f"<th>{h}</th>" in text or f'<th class="l">{h}</th>' in text, h
    body = text.split("Sweeps in measuring order")[1]
    rows = re.findall(r"<tr><td[^>]*>(\d+)</td>(.*?)</tr>", body)
    assert [int(r[0]) for r in rows] == list(range(1, len(doc["sweeps"]) + 1))
    for (_, row), s in zip(rows, doc["sweeps"], strict=True):
        cells = re.findall(r"<td[^>]*>(.*?)</td>", row)
        assert cells[0] == str(s["tooth"]) and cells[1] == s["flank"]
        assert cells[2] == str(s["index"]) and cells[4] == str(s["lines"])
        assert cells[7] == f"{s['speed_mm_s']:.3f}" and cells[9] == f"{s['time_s']:.3f}"
        assert f"{s['omega_start_deg']:.3f} →" in cells[8]
    assert f"{doc['totals']['time_s']:.3f}" in text
    for s_no, s in enumerate(doc["sweeps"], start=1):
        tag = f"sweep {s_no} (tooth {s['tooth']} {s['flank']})"
        assert f"stripes: {tag}" in text and f"sweep path: {tag}, {s['lines']} lines" in text


def test_the_stripes_lie_on_their_flanks_and_the_paths_are_the_planned_sweeps(line_plan):
    from gearsight.geometry.frames import rotate_z
    from gearsight.io.files import load_gear, load_sensor
    from gearsight.io.scene_file import load_scene
    from gearsight.io.sweep_plan_in import load_sweep_plan, sweeps_of
    from gearsight.metrology.deviations import transverse_coordinates
    from gearsight.outputs.report.sweeps import SHOWN_LINES, sweep_geometry
    from gearsight.planning.sweeps import line_poses
    from gearsight.sight.scene import Scene

    _, gear, plan = line_plan
    doc = load_sweep_plan(plan)
    g = load_gear(gear).gear
    sensor = load_sensor(doc["probe"])
    geoms = sweep_geometry(doc, g, sensor, Scene(g, sensor.probe, load_scene(doc["scene"])))
    for geo, s in zip(geoms, sweeps_of(doc), strict=True):
        omega, _, e_m = line_poses(g, s)
        assert np.max(np.abs(geo["path"] - rotate_z(e_m, -omega))) < 1e-9
        assert len(geo["lines"]) == min(SHOWN_LINES, s.lines) and geo["lines"][-1] == s.lines - 1
        assert geo["points"] > 0
        for e, p in zip(geo["emitters"], geo["stripes"], strict=True):
            if not p.shape[0]:
                continue
            tc = transverse_coordinates(g, s.flank, p, tooth=s.tooth)
            assert np.max(np.abs(tc.offset)) < 1e-6  # on the ideal flank
            # in the depth of field along the sensor axis (gear frame at this line)
            w = omega[np.argmin(np.linalg.norm(rotate_z(e_m, -omega) - e, axis=1))]
            depth = (p - e) @ rotate_z(np.asarray(s.a), -w)
            assert np.all(np.abs(depth - sensor.standoff) <= 0.5 * sensor.depth_of_field + 1e-9)


def test_bad_report_options_on_a_line_plan(line_plan, tmp_path):
    _, _, plan = line_plan
    for args, field in (
        (["--probe", "typical-plt"], "--probe"),
        (["-o", tmp_path / "r.txt"], "-o"),
    ):
        rc, out, err = run_cli("report", plan, *args)
        assert rc == 2 and out == "" and err.count("\n") == 1, err
        assert err.startswith(f"gearsight: error: {field}:"), err
