"""Verify and the planner check the path the DMIS program commands within a setup (issue 11).

The program (``docs/dmis.md``) reaches each profile through a ``GOTO`` one
clearance back along the beam and leaves it the same way; between the points
the controller retracts and approaches. The constructed case: the probe looks
up at teeth 1 and 7 (head tilt A > 90 deg, beam rising 7.5 deg); the gear
stands on a 45 mm spacer on a table of 1000 mm diameter. Every pose and every
straight move between poses keeps the clearance (they run at one height); a
100 mm ``GOTO`` clearance backs the probe out and 13 mm down (100 sin 7.5
deg) onto the table top, which only the DMIS path check sees.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
from importlib.resources import files

import numpy as np
import pytest

from assertions import assert_positions_close
from cases import coarse_scene
from conftest import TABLE1
from gearsight.geometry.points import PointSpec, inspection_points
from gearsight.io.files import load_gear, load_head, load_machine, load_probe
from gearsight.io.output import to_json
from gearsight.io.plan_in import gear_from_plan
from gearsight.io.plan_out import plan_document, visibility_record
from gearsight.jobs.plan import job_windows
from gearsight.jobs.verify import scene_for_plan, verify_plan
from gearsight.jobs.verify_moves import dmis_blocks, dmis_distances
from gearsight.outputs.dmis.text import LENGTH_DECIMALS
from gearsight.outputs.dmis.writer import ExportOptions, build_program
from gearsight.planning.margins import Margins, tighten_probe
from gearsight.planning.moves import DIRECT, SetupMoves
from gearsight.planning.plan import PlanOptions, make_plan
from gearsight.sight.dmis_path import (
    BETWEEN,
    INTO,
    OUT,
    PROFILE_TO_PROFILE,
    profile_runs,
    setup_segments,
)
from gearsight.sight.dmis_path import DIRECT as DIRECT_LEG
from gearsight.sight.scene import Scene

DMIS_KIND = "clearance on the DMIS path"


def test_the_segments_of_two_profiles_by_hand():
    a = np.array([0.0, 1.0, 0.0])
    ref = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    segs = setup_segments(ref, a, [[0, 1], [2]], approach=2.0, retract=3.0, clearance=10.0)
    got = [(s.leg, s.profile, s.measurement, s.start.tolist(), s.end.tolist()) for s in segs]
    assert got == [
        (INTO, 0, 0, [0, -10, 0], [0, -2, 0]),
        (INTO, 0, 0, [0, -2, 0], [0, 0, 0]),
        (BETWEEN, 0, 0, [0, 0, 0], [0, -3, 0]),
        (BETWEEN, 0, 0, [0, -3, 0], [5, -2, 0]),
        (BETWEEN, 0, 0, [5, -2, 0], [5, 0, 0]),
        (OUT, 0, 1, [5, 0, 0], [5, -3, 0]),
        (OUT, 0, 1, [5, -3, 0], [5, -10, 0]),
        (PROFILE_TO_PROFILE, 1, 2, [5, -10, 0], [20, -10, 0]),
        (INTO, 1, 2, [20, -10, 0], [20, -2, 0]),
        (INTO, 1, 2, [20, -2, 0], [20, 0, 0]),
        (OUT, 1, 2, [20, 0, 0], [20, -3, 0]),
        (OUT, 1, 2, [20, -3, 0], [20, -10, 0]),
    ]
    # consecutive: the path is connected; zero distances leave no zero-length move
    assert all(np.array_equal(p.end, q.start) for p, q in zip(segs[:-1], segs[1:], strict=True))
    segs = setup_segments(ref, a, [[0, 1], [2]], approach=0.0, retract=0.0, clearance=0.0)
    assert [s.leg for s in segs] == [BETWEEN, PROFILE_TO_PROFILE]
    # straight from profile to profile: the next PTMEAS backs off, moves, goes in
    segs = setup_segments(ref, a, [[0, 1], [2]], 2.0, 3.0, 10.0, direct=[False, True])
    got = [(s.leg, s.profile, s.measurement, s.start.tolist(), s.end.tolist()) for s in segs]
    assert got[5:8] == [
        (DIRECT_LEG, 1, 1, [5, 0, 0], [5, -3, 0]),
        (DIRECT_LEG, 1, 1, [5, -3, 0], [20, -2, 0]),
        (DIRECT_LEG, 1, 1, [20, -2, 0], [20, 0, 0]),
    ]
    assert [s.leg for s in segs] == [INTO] * 2 + [BETWEEN] * 3 + [DIRECT_LEG] * 3 + [OUT] * 2
    assert all(np.array_equal(p.end, q.start) for p, q in zip(segs[:-1], segs[1:], strict=True))
    with pytest.raises(ValueError, match="flags"):
        setup_segments(ref, a, [[0, 1], [2]], 2.0, 3.0, 10.0, direct=[True])
    assert profile_runs(["a", "a", "b", "a", "a"]) == [[0, 1], [2], [3, 4]]


def test_blocks_join_the_parts_of_a_split_setup_only():
    s = [
        {"kind": "fixed", "head": {"index": 1}, "table_angle": 0.5},
        {"kind": "fixed", "head": {"index": 1}, "table_angle": 0.5},
        {"kind": "fixed", "head": {"index": 1}, "table_angle": 0.7},
        {"kind": "rotary_scan", "head": {"index": 1}, "table_angle": 0.7},
        {"kind": "fixed", "head": {"index": 2}, "table_angle": 0.7},
    ]
    assert dmis_blocks(s) == [[0, 1], [2], [4]]
    assert dmis_distances({"settings": {"clearance_mm": 25.0}}) == (2.0, 2.0, 25.0)
    e = ExportOptions()
    assert dmis_distances({}) == (e.approach_mm, e.retract_mm, e.clearance_mm)


@pytest.fixture(scope="module")
def upward(tmp_path_factory):
    """The plan of the constructed case, with head tilts A > 90 deg only (about a second)."""
    d = tmp_path_factory.mktemp("dmis_path")
    text = (files("gearsight") / "data/scenes/default.toml").read_text(encoding="utf-8")
    coarse = coarse_scene(text)
    (d / "scene.toml").write_text(coarse, encoding="utf-8")
    gf = load_gear(TABLE1)
    spec = PointSpec(**{**gf.points.__dict__, "teeth": [1, 7], "sections": 1})
    pts = inspection_points(gf.gear, dataclasses.replace(spec, points_per_profile=8))
    head = load_head("ph10")
    up = np.nonzero(head.positions.a[:, 2] > 0.1)[0]  # the beam rises: A > 90 deg
    index = head.positions.subset(up)
    probe = load_probe()
    times, machine = load_machine()
    w, exact = job_windows(gf.gear, pts, index, tighten_probe(probe, Margins().angle), "exact",
                           str(d / "scene.toml"), None)  # fmt: skip
    plan = make_plan(gf.gear, pts, index, probe, times, PlanOptions(), w,
                     scene=exact.predicate.scene)  # fmt: skip
    doc = plan_document(plan, gf.gear, gf.path, pts, index, head.name, probe, times, machine)
    doc["visibility"] = visibility_record(exact)
    doc = json.loads(to_json(doc))
    assert doc["complete"]
    big = copy.deepcopy(doc)
    big["visibility"]["scene"]["table"]["diameter"] = 1000.0
    big["visibility"]["scene"]["fixture"]["support_height"] = 45.0
    return {"doc": doc, "big": big, "plan": plan, "pts": pts, "index": index, "probe": probe,
            "times": times}  # fmt: skip


def test_the_writers_gotos_are_the_path_models(upward):
    doc = upward["doc"]
    _, checker = verify_plan(doc)
    ref_g, a_g, _ = checker._poses
    _, _, clearance = dmis_distances(doc)
    standoff = doc["probe"]["parameters"]["standoff_mm"]
    want = []
    first = 0
    for s in doc["setups"]:
        meas = s["measurements"]
        rows = np.arange(first, first + len(meas))
        first += len(meas)
        runs = profile_runs([(m["tooth"], m["flank"], m["section"]) for m in meas])
        direct = [k > 0 and s["profile_moves"] == "direct" for k in range(len(runs))]
        segs = setup_segments(ref_g[rows], a_g[rows], runs, 2.0, 2.0, clearance, direct)
        for k in range(len(runs)):  # the GOTO into and out of each profile, in program order
            into = [g for g in segs if g.profile == k and g.leg == INTO]
            out = [g for g in segs if g.profile == k and g.leg == OUT]
            if into:  # entered through its GOTO
                want.append(into[0].start + standoff * a_g[rows[0]])  # the measuring point
            if out:  # left through its GOTO
                want.append(out[-1].end + standoff * a_g[rows[0]])
    program = build_program(doc, options=ExportOptions(alignment_passes=0))
    got = [
        [float(v) for v in m.groups()]
        for m in re.finditer(r"^GOTO/([-0-9.]+),([-0-9.]+),([-0-9.]+)$", program.text, re.M)
    ]
    assert len(got) == len(want) > 2
    assert_positions_close(np.array(got), np.array(want), atol=0.5 * 10.0**-LENGTH_DECIMALS)


def test_verify_catches_the_goto_into_a_big_table_that_the_straight_moves_miss(upward):
    violations, checker = verify_plan(upward["doc"])
    assert violations == []  # the plan as made, default table, 10 mm clearance
    violations, checker = verify_plan(upward["big"])
    assert violations == []  # big table, 10 mm clearance: poses and straight moves clear
    far = copy.deepcopy(upward["big"])
    far["settings"]["clearance_mm"] = 100.0
    violations, checker = verify_plan(far)
    assert set(checker.kinds()) == {DMIS_KIND}, violations
    assert all("GOTO clearance 100 mm, approach 2 mm, retract 2 mm" in v for v in violations)
    legs = {re.search(r"DMIS path, ([a-z ]+) \(", v).group(1) for v in violations}
    assert legs == {INTO, OUT}
    # the GOTO leg in and out of every profile the program enters through a GOTO: all of a
    # setup's profiles, or only its first and last when it moves straight between them
    n_gotos = sum(1 if s["profile_moves"] == "direct" else len(s["scans"]) for s in far["setups"])
    assert len(violations) == 2 * n_gotos
    # the default table does not reach there: the same path clears it
    near = copy.deepcopy(far)
    near["visibility"]["scene"]["table"]["diameter"] = 320.0
    near["visibility"]["scene"]["fixture"]["support_height"] = 30.0
    assert verify_plan(near)[0] == []


def test_the_planner_forbids_a_move_whose_dmis_path_hits(upward):
    """At 100 mm the GOTO legs hit the big table: a route or a setup change through them is out.

    A direct move within a setup does not go through the ``GOTO`` points (the
    program moves straight to the next approach point, ``docs/dmis.md``), so
    it stays direct; the retracted route, and every change of setup, goes out
    to a ``GOTO`` and is refused.
    """
    big = upward["big"]
    pts, index, probe, times = upward["pts"], upward["index"], upward["probe"], upward["times"]
    setups = upward["plan"].setups
    assert len(setups) >= 2
    s = next(s for s in setups if s.points.size >= 2)
    u, v = s.points[:1], s.points[-1:]
    for retract, goto_ok in ((10.0, True), (100.0, False)):
        spec = scene_for_plan(big, retract=retract)
        scene = Scene(gear_from_plan(big), probe, spec)
        moves = SetupMoves(scene, pts, index, probe.standoff, times)
        _, got = moves.costs(s, u, v)
        assert got.tolist() == [DIRECT]
        ref_u, a_g, o_g = moves._poses(s, u)
        ref_v, _, _ = moves._poses(s, v)
        assert scene.clearance_ok(ref_u, a_g, o_g, sweep=ref_v - ref_u).all()  # straight: clear
        assert moves._dmis_path_ok(ref_u, ref_v, a_g, o_g, False).tolist() == [goto_ok]
        assert moves._dmis_path_ok(ref_u, ref_v, a_g, o_g, True).tolist() == [True]
        assert (moves.changes.unclear(setups) == []) == goto_ok


def test_verify_checks_the_program_as_exported_with_other_distances(upward, tmp_path, capsys):
    """``verify --approach/--retract/--clearance``: the distances ``export`` was given."""
    from gearsight.cli import main

    p = tmp_path / "big.json"
    p.write_text(json.dumps(upward["big"]))

    def run(*extra):
        capsys.readouterr()
        rc = main(["verify", str(p), *extra])
        got = capsys.readouterr()
        return rc, got.out, got.err

    rc, out, _ = run()  # the plan's settings: 10 mm GOTO, 2 mm approach and retract
    assert rc == 0, out
    assert "DMIS GOTO 10 mm, approach 2 mm, retract 2 mm: 0 violation(s)" in out
    rc, out, _ = run("--clearance", "100")  # the GOTO legs reach the big table
    assert rc == 1
    lines = [x for x in out.splitlines() if not x.startswith("gearsight verify:")]
    assert lines and all("GOTO clearance 100 mm" in x or "retracted" in x or "(100 mm)" in x
                         for x in lines)  # fmt: skip
    assert any(DMIS_KIND in x for x in lines)
    rc, out, _ = run("--approach", "100")  # every PTMEAS approaches from 100 mm back
    assert rc == 1
    lines = [x for x in out.splitlines() if not x.startswith("gearsight verify:")]
    assert lines and all("approach 100 mm" in x for x in lines)
    legs = {re.search(r"DMIS path, ([a-z ]+) \(", x).group(1) for x in lines}
    assert BETWEEN in legs
    rc, out, _ = run("--retract", "100")
    assert rc == 1 and all("retract 100 mm" in x for x in out.splitlines()[:-1])
    rc, out, err = run("--retract", "-1")
    assert rc == 2 and out == "" and err.strip().count("\n") == 0 and "--retract" in err
