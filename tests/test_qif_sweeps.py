"""QIF 3.0 documents of line-scan plans and of their clouds' evaluations (``docs/qif.md``).

Validated against the official schemas (``test_qif.load_schema``:
``GEARSIGHT_QIF_SCHEMAS`` or ../shared/qif/3.0).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gearsight.outputs.qif import QIF_NS
from runner import run_cli
from test_qif import _validate, load_schema

NS = {"q": QIF_NS}


@pytest.fixture(scope="module")
def schema():
    return load_schema()


@pytest.fixture(scope="module")
def sweep_qif(line_plan, tmp_path_factory):
    d, gear, plan = line_plan
    out = tmp_path_factory.mktemp("sweepqif") / "ls.qif"
    rc, _, err = run_cli("export", plan, "--qif", out)
    assert rc == 0, err
    return out.read_text(encoding="utf-8")


def _attrs(el):
    return {a.get("name"): a.get("value") for a in el.find("q:Attributes", NS)}


def test_the_sweep_plan_validates_and_holds_the_sweeps(line_plan, schema, sweep_qif):
    from gearsight.io.files import load_gear
    from gearsight.io.sweep_plan_in import load_sweep_plan, sweeps_of
    from gearsight.planning.sweeps import line_poses

    _validate(schema, sweep_qif)
    _, gear, plan = line_plan
    g = load_gear(gear).gear
    doc = load_sweep_plan(plan)
    sweeps = sweeps_of(doc)
    root = ET.fromstring(sweep_qif)
    steps = root.findall(".//q:OrderedPlanRoot/q:Steps/q:NumberedPlanElement", NS)
    assert len(steps) == len(sweeps)
    items = {e.get("id"): e.find("q:FeatureName", NS).text
             for e in root.iter(f"{{{QIF_NS}}}PointDefinedSurfaceFeatureItem")}  # fmt: skip
    for el, s in zip(steps, sweeps, strict=True):
        act = el.find("q:MeasureSpecifiedFeatures", NS)
        at = _attrs(act)
        omega, _, e_m = line_poses(g, s)
        assert int(at["lines"]) == s.lines and int(at["head_index"]) == s.index
        assert abs(float(at["table_angle_start_deg"]) - math.degrees(omega[0])) < 1e-8
        assert abs(float(at["table_angle_end_deg"]) - math.degrees(omega[-1])) < 1e-8
        assert abs(float(at["speed_mm_s"]) - s.speed) < 1e-8
        e0 = np.array([float(x) for x in at["emitter_start_mm"].split()])
        assert np.max(np.abs(e0 - e_m[0])) < 1e-6
        (fid,) = [i.text for i in act.find("q:FeatureItemIds", NS)]
        assert items[fid] == f"T{s.tooth}{'R' if s.flank > 0 else 'L'}"
    # the defining points lie on the involute: radius sqrt(r_b^2 + L^2) at the area's corners
    (l0, l1), (z0, z1) = doc["area"]["roll_length_mm"], doc["area"]["z_mm"]
    want = [(z0, l0), (z0, l1), (z1, l1), (z1, l0), ((z0 + z1) / 2, (l0 + l1) / 2)]
    for nom in root.iter(f"{{{QIF_NS}}}PointDefinedSurfaceFeatureNominal"):
        pts = nom.findall("q:DefiningPoints/q:DefiningPoint", NS)
        assert len(pts) == 5
        for dp, (z, L) in zip(pts, want, strict=True):
            p = np.array([float(x) for x in dp.find("q:Point", NS).text.split()])
            n = np.array([float(x) for x in dp.find("q:Normal", NS).text.split()])
            assert abs(math.hypot(p[0], p[1]) - math.hypot(g.base_radius, L)) < 1e-6
            assert abs(p[2] - z) < 1e-6 and abs(np.linalg.norm(n) - 1) < 1e-8


def test_the_clouds_evaluation_writes_valid_qif_results(line_plan, schema, tmp_path):
    d, gear, plan = line_plan
    cloud = tmp_path / "c.csv"
    rc, _, err = run_cli("simulate", plan, "--deviations", d / "dev.toml", "--no-probe-error",
                         "-o", cloud)  # fmt: skip
    assert rc == 0, err
    q = tmp_path / "r.qif"
    rc, _, err = run_cli("evaluate", gear, cloud, "-o", tmp_path / "e.json", "--qif", q)
    assert rc == 0, err
    text = q.read_text(encoding="utf-8")
    _validate(schema, text)
    root = ET.fromstring(text)
    names = [e.text for e in root.iter(f"{{{QIF_NS}}}Name")]
    assert "f_Halpha" in names and "f_Hbeta" in names
