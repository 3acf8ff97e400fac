"""The README's main job, end to end on the Table 1 gear (8 min at load 8: three mounts)."""

from __future__ import annotations

import json

import pytest

from conftest import TABLE1
from gearsight.cli import main
from gearsight.io.plan_in import load_plan
from gearsight.outputs.dmis import DEFAULT_DIALECT, check_syntax


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("main") / "out"
    assert main(["main", TABLE1, "-o", str(d)]) == 0
    return d


def test_main_job_writes_every_output(out):
    expected = {
        "points.json",
        "points.csv",
        "fig14-15-constant-omega.json",
        "plan.json",
        "plan.csv",
        "plan-paper.json",
        "plan-planes.json",
        "plan.dms",
        "plan.qif",
        "report.html",
        "measured.csv",
        "eval.json",
        "eval.html",
        "results.qif",
        "verify.txt",
        "plan-summary.txt",
        "path-cost-ratios.json",
        "sensor-comparison.json",
    }
    names = {p.name for p in out.iterdir()}
    assert expected <= names, sorted(expected - names)
    assert not [n for n in names if n.startswith(".")], "temporary files left"


def test_main_job_plan_is_exact_complete_and_verified(out):
    plan = load_plan(out / "plan.json")
    assert plan["visibility"]["mode"] == "exact"
    assert plan["unreachable"] == []
    assert plan["totals"]["counts"]["points"] == 30 * 2 * 8 * 40
    lines = (out / "verify.txt").read_text().splitlines()
    assert lines[0].startswith("gearsight verify plan.json") and lines[0].endswith(
        ": 0 violation(s)"
    )
    assert any(
        x.startswith("gearsight verify plan-paper.json") and x.endswith(" 0 violation(s)")
        for x in lines
    )
    # the collision-plane plan is kept for comparison, and it is not safe in 3D
    planes = [x for x in lines if x.startswith("gearsight verify plan-planes.json")]
    assert len(planes) == 1 and not planes[0].endswith(": 0 violation(s)")
    # ... and it records that verification itself
    rec = load_plan(out / "plan-planes.json")["verification"]
    assert rec["by"] == "gearsight main"
    assert planes[0].split(": ")[1].startswith(f"{rec['violations']} violation(s) ")
    assert "verification" not in plan


def test_main_job_report_compares_exact_windows_and_warns_of_nothing(out):
    text = (out / "report.html").read_text(encoding="utf-8")
    assert "windows recomputed as exact 3D windows in the scene" in text
    assert "lie outside their window" not in text
    assert 'class="warn"' not in text


def test_main_job_dmis_and_fig_results(out):
    text = (out / "plan.dms").read_text(encoding="ascii")
    assert check_syntax(text, DEFAULT_DIALECT) == []
    figs = json.loads((out / "fig14-15-constant-omega.json").read_text())
    assert figs and all(r["empty_points"] == 0 and r["constant_omega"] for r in figs)
    summary = json.loads((out / "eval.json").read_text())["summary"]
    names = {
        "f_pt",
        "F_p",
        "F_alpha",
        "f_falpha",
        "f_Halpha",
        "F_beta",
        "f_fbeta",
        "f_Hbeta",
        "F_r",
    }
    assert names <= set(summary["classes"])
    assert summary["overall_class"] in range(1, 13)


def test_main_job_qif_files_validate(out):
    from lxml import etree

    from test_qif import load_schema

    schema = load_schema()
    for name in ("plan.qif", "results.qif"):
        schema.assertValid(etree.parse(str(out / name)))


def test_main_job_chooses_the_mount_and_its_plan_survives_the_perturbations(out):
    plan = load_plan(out / "plan.json")
    mount = plan["head"]["mount"]
    cands = mount["candidates"]
    assert sorted(c["probe_roll_deg"] for c in cands) == [-90.0, 0.0, 90.0]
    best = min(cands, key=lambda c: (c["unreachable_points"], c["total_s"]))
    assert mount["probe_roll_deg"] == best["probe_roll_deg"]
    assert plan["totals"]["total_s"] == pytest.approx(best["total_s"], abs=1e-6)
    # the tubes were kept, and the plan holds under the set-up errors (table +-delta_omega too)
    assert plan["visibility"]["beam_radius_mm"] > 0 and plan["visibility"]["aperture_radius_mm"] > 0
    lines = (out / "verify.txt").read_text().splitlines()
    pert = [x for x in lines if x.startswith("gearsight verify --perturb plan.json")]
    assert len(pert) == 1 and pert[0].endswith(" with 0 violation(s)"), pert


def test_main_job_compares_the_point_laser_with_the_line_scanner(out):
    """sensor-comparison.json: both sensors on every flank, coverage checked independently."""
    import numpy as np

    from gearsight.io.files import load_gear
    from gearsight.jobs.verify_sweeps import _grid
    from gearsight.metrology.simulate import planned_measurements

    rec = json.loads((out / "sensor-comparison.json").read_text(encoding="utf-8"))
    pl, ls = rec["point_laser"], rec["line_scanner"]
    plan = load_plan(out / "plan.json")
    g = load_gear(TABLE1).gear
    assert rec["flanks"] == 2 * g.teeth
    # the point laser's figures are those of the main job's plan
    assert pl["machine_time_s"] == plan["totals"]["total_s"]
    pm = planned_measurements(plan)
    assert pl["points"] == len(pm) and pl["flanks"] == 2 * g.teeth
    # its coverage, by the verify checker's own density grid
    area = (tuple(rec["area"]["roll_length_mm"]), tuple(rec["area"]["z_mm"]))
    d = rec["density"]
    shares = []
    for t in range(1, g.teeth + 1):
        for f in (1, -1):
            on = (pm.tooth == t) & (pm.flank == f)
            occ = _grid(
                g.base_radius * pm.roll[on],
                pm.z[on],
                g.base_radius,
                area,
                d["cell_arc_mm"],
                d["cell_z_mm"],
            )
            shares.append(occ.mean())
    assert abs(pl["coverage"] - float(np.mean(shares))) < 1e-12
    assert 0.0 < pl["coverage"] < 0.5  # 8 sections of 40 points: a few rows of cells
    # the line scanner covers every cell of every flank, faster than its baseline order
    assert ls["flanks_swept"] == 2 * g.teeth and ls["unreachable"] == []
    assert ls["coverage"] == 1.0 and ls["points"] > 10 * pl["points"]
    assert ls["lower_bound_s"] <= ls["machine_time_s"] <= ls["baseline_time_s"]
    assert ls["housing"] is not None
    for r in (pl, ls):
        assert r["rms_noise_um"] > 0 and r["traces"] > 0 and r["u_f_Halpha_median_um"] > 0
    summary = (out / "plan-summary.txt").read_text(encoding="utf-8")
    assert "point laser vs line scanner" in summary
    assert f"{ls['machine_time_s']:7.1f} s machine time" in summary
