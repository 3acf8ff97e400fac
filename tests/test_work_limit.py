"""A deterministic work limit for the cover (issue 16): the same plan bytes, limit hit or not."""

import json

import pytest

from conftest import TABLE1
from gearsight.cli import main

pytest.importorskip("ortools")


def plan(tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    args = ["plan", str(TABLE1), "--teeth", "1,2,3,4,5,6", "--probe-roll", "0", "-o", str(out)]
    assert main([*args, *extra]) == 0
    return out.read_bytes()


def test_a_job_that_hits_its_work_limit_gives_byte_identical_plans(tmp_path):
    first = plan(tmp_path, "a", "--work-limit", "1e-4")
    second = plan(tmp_path, "b", "--work-limit", "1e-4")
    assert first == second
    o = json.loads(first)["optimality"]
    assert o["status"] == "work_limit"  # the limit was hit
    assert "deterministic work limit" in o["solver"]
    assert 0.0 <= o["dual_bound_s"] <= o["cover_objective_s"]
    assert o["gap"] == pytest.approx(1 - o["dual_bound_s"] / o["cover_objective_s"], abs=1e-8)


def test_a_large_work_limit_reaches_the_highs_optimum(tmp_path):
    highs = json.loads(plan(tmp_path, "h"))["optimality"]
    cpsat = json.loads(plan(tmp_path, "c", "--work-limit", "100"))["optimality"]
    assert highs["status"] == "optimal" and highs["gap"] == 0.0
    assert cpsat["status"] == "optimal" and cpsat["gap"] < 1e-5
    assert cpsat["cover_objective_s"] == pytest.approx(highs["cover_objective_s"], abs=1e-6)


def test_a_bad_work_limit_exits_2(tmp_path, capsys):
    assert main(["plan", str(TABLE1), "--work-limit", "0", "-o", str(tmp_path / "x.json")]) == 2
    assert "--work-limit" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_an_all_teeth_plan_that_hits_its_work_limit_is_identical_over_runs(table1, probe):
    """The tooth-symmetric cover: greedy, one-position CP-SAT, then the main CP-SAT, limit hit."""
    from gearsight.geometry.points import PointSpec, inspection_points
    from gearsight.io.files import load_head
    from gearsight.planning.margins import Margins, tighten_probe
    from gearsight.planning.plan import PlanOptions, make_plan
    from gearsight.sight.windows import compute_windows

    index = load_head("ph10").head.positions(0.0)  # the mount of --probe-roll 0
    pts = inspection_points(table1, PointSpec(teeth="all", sections=8, points_per_profile=4))
    margins = Margins()  # gearsight plan's defaults
    w = compute_windows(table1, pts, index, tighten_probe(probe, margins.angle))
    opts = PlanOptions(work_limit=1e-4, margins=margins)

    def run():
        p = make_plan(table1, pts, index, probe, options=opts, windows=w)
        setups = [(s.index, s.table_angle, list(map(int, s.scans))) for s in p.setups]
        doc = {"setups": setups, "opt": p.optimality, "totals": p.totals}
        return json.dumps(doc, default=float)

    first, second = run(), run()
    assert first == second
    o = json.loads(first)["opt"]
    assert o["status"] == "work_limit"  # the limit was hit
    t = o["tooth_symmetry"]
    bound = max(o["dual_bound_s"], o["lower_bound_s"])
    assert bound == pytest.approx(max(t["quotient_lp_bound_s"], t["counting_bound_s"]), abs=1e-9)
    assert t["counting_bound_s"] > o["dual_bound_s"]  # here the symmetry proves more than CP-SAT
    assert 0.0 < bound < o["cover_objective_s"]
    assert o["gap"] == pytest.approx(1 - bound / o["cover_objective_s"], abs=1e-8)


def test_plan_files_of_a_job_that_hits_its_work_limit_are_byte_identical(tmp_path, table1, probe):
    """Whole plan files (windows, cover at its limit, sequencing, both layouts), run three times."""

    from gearsight.geometry.points import PointSpec, inspection_points
    from gearsight.io.files import load_head, load_machine
    from gearsight.io.plan_stream import write_plan_files
    from gearsight.planning.margins import Margins, tighten_probe
    from gearsight.planning.plan import PlanOptions, make_plan
    from gearsight.sight.windows import compute_windows

    index = load_head("ph10").head.positions(0.0)
    pts = inspection_points(table1, PointSpec(teeth="all", sections=8, points_per_profile=4))
    margins = Margins()
    times, mname = load_machine("default")
    opts = PlanOptions(work_limit=1e-4, margins=margins)
    digests = []
    for k in range(3):
        w = compute_windows(table1, pts, index, tighten_probe(probe, margins.angle))
        p = make_plan(table1, pts, index, probe, times, options=opts, windows=w)
        o = p.optimality
        assert o["status"] == "work_limit"  # the limit was hit, every run
        assert 0.0 < o["lower_bound_s"] < o["cover_objective_s"]  # bound and gap recorded
        assert 0.0 < o["gap"] < 1.0 and 0.0 <= o["total_gap"] < 1.0
        for layout in ("rows", "columns"):
            d = tmp_path / f"{k}-{layout}"
            d.mkdir()
            f = write_plan_files(
                d, p, table1, "t1.toml", pts, index, "ph10", probe, times, mname, layout=layout
            )
            digests.append((layout, f["plan.json"]["sha256"], f["plan.csv"]["sha256"]))
    assert len(set(digests)) == 2  # one digest per layout, the same over the three runs
    rows = (tmp_path / "0-rows" / "plan.json").read_bytes()
    assert all((tmp_path / f"{k}-rows" / "plan.json").read_bytes() == rows for k in (1, 2))
