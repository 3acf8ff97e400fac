"""gearsight verify: exact plans pass; corrupted plans and collision-plane plans do not."""

import copy
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from cases import PH10_SUBSET_HEAD, coarse_scene
from conftest import TABLE1
from gearsight.cli import main
from gearsight.geometry.flank import FLANK_SIGNS, flank_surface
from gearsight.geometry.frames import rotate_z
from gearsight.io.files import load_gear
from gearsight.sight.probe import orientation_angles

HEAD = PH10_SUBSET_HEAD

GEAR_POINTS = """
[points]
teeth = [1, 2]
flanks = ["right", "left"]
sections = 2
points_per_profile = 6
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("verify")
    gear_text = open(TABLE1).read().split("[points]")[0] + GEAR_POINTS
    (d / "gear.toml").write_text(gear_text)
    (d / "head.toml").write_text(HEAD)
    scene = open(
        __import__("importlib.resources").resources.files("gearsight") / "data/scenes/default.toml"
    ).read()
    # a coarser visibility mesh keeps the tests fast; the plan records it
    coarse = coarse_scene(scene)
    assert coarse != scene
    (d / "scene.toml").write_text(coarse)
    return d


def plan_file(files, name, *extra):
    out = files / f"{name}.json"
    if not out.exists():
        rc = main(
            [
                "plan",
                str(files / "gear.toml"),
                "--head",
                str(files / "head.toml"),
                "--scene",
                str(files / "scene.toml"),
                "-o",
                str(out),
                *extra,
            ]
        )
        assert rc == 0
    return out


@pytest.fixture(scope="module")
def exact_plan(files):
    return plan_file(files, "exact", "--visibility", "exact")


def verify(path, capsys, *extra):
    capsys.readouterr()
    rc = main(["verify", str(path), *extra])
    out = capsys.readouterr()
    return rc, out.out, out.err


def write(files, name, doc):
    p = files / f"{name}.json"
    p.write_text(json.dumps(doc))
    return p


def recompute(doc, k, omega=None, head=None):
    """Rewrite setup k consistently for a new table angle or head (geometry stays valid)."""
    gear = load_gear(TABLE1).gear
    s = doc["setups"][k]
    if head is not None:
        s["head"] = head
    if omega is not None:
        s["table_angle"] = omega
        s.pop("common_arc", None)
    a, o = np.array(s["head"]["a"]), np.array(s["head"]["o"])
    standoff = doc["probe"]["parameters"]["standoff_mm"]
    for m in s["measurements"]:
        w = (
            m.get("table_angle", s["table_angle"])
            if s["kind"] == "rotary_scan"
            else s["table_angle"]
        )
        f = flank_surface(gear, m["tooth"], FLANK_SIGNS[m["flank"]], m["z"], m["roll"])
        m["probe_position"] = (rotate_z(f.position, w) - standoff * a).tolist()
        m["probe_direction"] = a.tolist()
        al, ph = orientation_angles(rotate_z(f.normal, w), a, o)
        m["alpha"], m["phi"] = float(al), float(ph)


def violation_lines(out):
    return [line for line in out.splitlines() if not line.startswith("gearsight verify:")]


def geometry_lines(out):
    keys = ("probe_position", "probe_direction", "recorded (alpha", "position differs", "normal")
    return [line for line in violation_lines(out) if any(k in line for k in keys)]


def three_d_lines(out):
    keys = ("allowable region", "blocked", "clearance", "not proven clear")
    return [line for line in violation_lines(out) if any(k in line for k in keys)]


# -- plans that must pass ---------------------------------------------------------


def test_exact_plan_passes_verify(exact_plan, capsys):
    doc = json.loads(exact_plan.read_text())
    assert doc["visibility"]["mode"] == "exact"
    assert doc["visibility"]["chordal_tolerance_mm"] == 0.004
    rc, out, _ = verify(exact_plan, capsys)
    assert rc == 0, out
    assert "0 violation(s)" in out


def test_exact_paper_method_plan_with_rotary_scans_passes_verify(files, capsys):
    p = plan_file(files, "paper", "--visibility", "exact", "--method", "paper")
    doc = json.loads(p.read_text())
    assert any(s["kind"] == "rotary_scan" for s in doc["setups"])
    rc, out, _ = verify(p, capsys)
    assert rc == 0, out


def test_exact_plan_with_a_larger_clearance_passes_verify(files, capsys):
    # with the beam's and receiver's tubes and the toe clamps, 8 mm leaves the lowest
    # section of two left flanks unreachable from this head: the plan names them
    p = plan_file(
        files, "wide", "--visibility", "exact", "--body-clearance", "8", "--allow-partial"
    )
    doc = json.loads(p.read_text())
    assert doc["visibility"]["clearance_mm"] == 8.0
    assert len(doc["unreachable"]) <= 4  # of 2 x 2 x 2 x 6 = 48 points
    assert all("in 3D" in u["reason"] for u in doc["unreachable"])
    rc, out, _ = verify(p, capsys)
    assert rc == 0, out
    # a plan that keeps 8 mm also keeps the default 2 mm
    rc2, out2, _ = verify(p, capsys, "--body-clearance", "2")
    assert rc2 == 0, out2


# -- corrupted plans --------------------------------------------------------------


def test_moved_table_angle_is_caught(files, exact_plan, capsys):
    doc = json.loads(exact_plan.read_text())
    k = next(i for i, s in enumerate(doc["setups"]) if s["kind"] == "fixed")
    bad = copy.deepcopy(doc)
    bad["setups"][k]["table_angle"] += 0.2
    rc, out, _ = verify(write(files, "moved-naive", bad), capsys)
    assert rc == 1 and geometry_lines(out)
    # moved past the end of its common arc, with every recorded quantity made consistent
    bad = copy.deepcopy(doc)
    lo, hi = doc["setups"][k]["common_arc"]
    recompute(bad, k, omega=(hi + 0.02) % (2 * math.pi))
    rc, out, _ = verify(write(files, "moved", bad), capsys)
    assert rc == 1
    assert not geometry_lines(out), out
    assert three_d_lines(out)
    assert all(line.startswith(f"setup {k} ") for line in three_d_lines(out))


def test_wrong_index_position_is_caught(files, exact_plan, capsys):
    doc = json.loads(exact_plan.read_text())
    k = 0
    h = doc["setups"][k]["head"]
    B = math.radians(h["B_deg"] + 180.0)
    A = math.radians(h["A_deg"])
    a = [-math.sin(A) * math.sin(B), math.sin(A) * math.cos(B), -math.cos(A)]
    o = [math.cos(B), math.sin(B), 0.0]  # probe roll 0: o = rot_z(B) rot_x(A) (1, 0, 0)
    other = {"index": h["index"], "A_deg": h["A_deg"], "B_deg": h["B_deg"] + 180.0, "a": a, "o": o}
    bad = copy.deepcopy(doc)
    bad["setups"][k]["head"] = other
    rc, out, _ = verify(write(files, "index-naive", bad), capsys)
    assert rc == 1 and geometry_lines(out)
    bad = copy.deepcopy(doc)
    recompute(bad, k, head=other)
    rc, out, _ = verify(write(files, "index", bad), capsys)
    assert rc == 1 and not geometry_lines(out) and three_d_lines(out), out
    # a head whose a does not follow from its A/B angles
    bad = copy.deepcopy(doc)
    bad["setups"][k]["head"]["B_deg"] += 45.0
    rc, out, _ = verify(write(files, "index-angles", bad), capsys)
    assert rc == 1 and "does not follow from A" in out


def test_missing_scan_is_caught(files, exact_plan, capsys):
    doc = json.loads(exact_plan.read_text())
    s = next(s for s in doc["setups"] if len(s["scans"]) > 1)
    gone = s["scans"].pop(0)
    key = (gone["tooth"], gone["flank"], gone["section"])
    s["measurements"] = [
        m for m in s["measurements"] if (m["tooth"], m["flank"], m["section"]) != key
    ]
    rc, out, _ = verify(write(files, "missing", doc), capsys)
    assert rc == 1
    label = f"scan (tooth {key[0]}, {key[1]} flank, section {key[2]})"
    assert label in out and "totals.counts.points" in out
    # with the counts made consistent the coverage check alone still catches it
    doc["totals"]["counts"]["points"] = sum(len(x["measurements"]) for x in doc["setups"])
    doc["totals"]["counts"]["scans"] = sum(len(x["scans"]) for x in doc["setups"])
    rc, out, _ = verify(write(files, "missing-consistent", doc), capsys)
    assert rc == 1 and label in out and "totals" not in out


def test_missing_points_of_a_scan_are_caught(files, exact_plan, capsys):
    doc = json.loads(exact_plan.read_text())
    s = doc["setups"][0]
    s["measurements"] = s["measurements"][:-2]
    doc["totals"]["counts"]["points"] -= 2
    rc, out, _ = verify(write(files, "short", doc), capsys)
    assert rc == 1 and "misses 2 of its 6 points" in out


def test_bad_input_exits_2(files, capsys):
    rc, out, err = verify(files / "nope.json", capsys)
    assert rc == 2 and err.count("\n") == 1 and "file not found" in err and out == ""
    p = files / "notjson.json"
    p.write_text("{")
    rc, _, err = verify(p, capsys)
    assert rc == 2 and "not valid JSON" in err
    p = write(files, "wrongkind", {"kind": "something"})
    rc, _, err = verify(p, capsys)
    assert rc == 2 and "not a gearsight plan" in err


# -- the collision planes --------------------------------------------------------


def test_a_collision_plane_plan_can_fail_verify(files, capsys):
    """With the head tilted up (A = 105 deg) the planes let the body hit the table."""
    head = files / "up.toml"
    head.write_text(HEAD.replace("a_min_deg = 60.0", "a_min_deg = 105.0"))
    out = files / "planes-up.json"
    argv = ["plan", str(files / "gear.toml"), "--head", str(head), "-o", str(out)]
    argv += ["--allow-partial", "--visibility", "planes", "--scene", str(files / "scene.toml")]
    assert main(argv) == 0
    rc, text, _ = verify(out, capsys)
    assert rc == 1
    lines = violation_lines(text)
    assert any("body / table" in line for line in lines)
    # gearsight plan verified it in the same scene and recorded the same result
    rec = json.loads(out.read_text())["verification"]
    assert rec["violations"] == len(lines) > 0


def test_a_plan_made_without_the_clamps_fails_verify_in_the_scene_with_them(files, capsys):
    """Verify sees the clamps, toe clamps included; a scene file can switch them off."""
    text = (files / "scene.toml").read_text()
    clamps = text.index("[scene.clamps]")
    off = text[:clamps] + text[clamps:].replace("enabled = true", "enabled = false", 1)
    on = text
    assert re.search(r"^toe_clamps = true", text, re.M)  # the default scene has them
    assert off != text
    (files / "no-clamps.toml").write_text(off)
    (files / "all-clamps.toml").write_text(on)
    out = files / "no-clamps.json"
    # Table 1's own points and the PH10 head: the optimal plan with rays as lines
    # measures low sections from over the table top, where the toe clamps are (the
    # plan with the default beam and aperture tubes happens to keep clear of them)
    args = ["plan", TABLE1, "--teeth", "1", "--visibility", "exact"]
    args += ["--beam-radius", "0", "--aperture-radius", "0"]
    args += ["--scene", str(files / "no-clamps.toml"), "-o", str(out)]
    assert main(args) == 0
    rc, text_out, _ = verify(out, capsys)  # the plan's own scene: no clamps
    assert rc == 0, text_out
    rc, text_out, _ = verify(out, capsys, "--scene", str(files / "all-clamps.toml"))
    assert rc == 1
    lines = three_d_lines(text_out)
    assert lines and any("toe clamps" in line for line in lines)


def test_a_partial_exact_plan_passes_with_its_unreachable_points_listed(files, capsys):
    head = files / "up-exact.toml"
    head.write_text(HEAD.replace("a_min_deg = 60.0", "a_min_deg = 105.0"))
    out = files / "exact-up.json"
    args = ["plan", str(files / "gear.toml"), "--head", str(head), "-o", str(out)]
    args += ["--scene", str(files / "scene.toml"), "--visibility", "exact"]
    assert main(args) == 3  # incomplete without --allow-partial ...
    assert main([*args, "--allow-partial"]) == 0
    doc = json.loads(out.read_text())
    assert doc["unreachable"] and all("in 3D" in u["reason"] for u in doc["unreachable"])
    rc, text, _ = verify(out, capsys)
    assert rc == 0, text
    assert "note: excepted: scan (tooth" in text


def test_verify_imports_no_planner_code(exact_plan):
    code = (
        "import argparse, sys\n"
        "from gearsight.cli.commands.verify import cmd_verify\n"
        f"rc = cmd_verify(argparse.Namespace(plan={str(exact_plan)!r}, probe=None, scene=None,"
        " body_clearance=None, retract=None))\n"
        "bad = [m for m in ('gearsight.planning.plan', 'gearsight.sight.windows',"
        " 'gearsight.sight.visibility', 'gearsight.planning.cover', 'gearsight.planning.path')"
        " if m in sys.modules]\n"
        "print(bad)\n"
        "sys.exit(1 if (rc or bad) else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


# -- other gears --------------------------------------------------------------------

ISO_GEAR = """
[gear]
name = "random {teeth}"
parameter_set = "iso21771"
teeth = {teeth}
normal_module = {module}
normal_pressure_angle_deg = {pressure}
helix_angle_deg = {helix}
hand = "{hand}"
profile_shift = {shift}
face_width = {width}

[points]
teeth = [1, {last}]
sections = 2
points_per_profile = 5
"""


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_exact_plans_of_seeded_random_gears_pass_verify(files, tmp_path, capsys, seed):
    """Spur and helical ISO gears of either hand: every exact plan passes verify."""
    rng = np.random.default_rng(seed)
    teeth = int(rng.integers(20, 60))
    helix = [0.0, float(rng.uniform(8, 30))][seed % 2 == 0 or seed == 13]
    hand = "spur" if helix == 0 else ("left" if seed == 13 else "right")
    gear = tmp_path / "gear.toml"
    gear.write_text(
        ISO_GEAR.format(
            teeth=teeth,
            last=teeth // 2,
            module=round(float(rng.uniform(2.5, 5.0)), 3),
            pressure=float(rng.choice([14.5, 20.0, 25.0])),
            helix=round(helix, 3),
            hand=hand,
            shift=round(float(rng.uniform(-0.2, 0.4)), 3),
            width=round(float(rng.uniform(12, 30)), 2),
        )
    )
    out = tmp_path / "plan.json"
    rc = main(
        [
            "plan",
            str(gear),
            "--head",
            str(files / "head.toml"),
            "--scene",
            str(files / "scene.toml"),
            "--visibility",
            "exact",
            "--allow-partial",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["totals"]["counts"]["points"] > 0, "the exact plan measures nothing"
    rc, text, _ = verify(out, capsys)
    assert rc == 0, violation_lines(text)[:5]


def test_a_setup_order_that_swings_the_probe_through_the_table_is_caught(files, exact_plan, capsys):
    """Two valid setups in a bad order: the head index between them, done retracted, hits.

    Setup 105 measures from below (head tilt A = 105 deg, the tilt joint below the
    table's top face but outside its rim); the next setup tilts the head to
    A = 60 deg. Indexing at the retracted pose swings the probe body down
    through A = 90 deg, level with the table, inside its rim. The other order
    (A = 60 deg first) indexes from above and keeps clear.
    """
    one_scan = (1, "right", 1)
    chosen = []
    for tilt in (105, 60):
        head = files / f"head-{tilt}.toml"
        head.write_text(
            HEAD.replace("a_min_deg = 60.0", f"a_min_deg = {tilt}.0")
            .replace("a_max_deg = 105.0", f"a_max_deg = {tilt}.0")
            .replace("b_min_deg = -180.0", "b_min_deg = 45.0")
            .replace("b_max_deg = 180.0", "b_max_deg = 45.0")
        )
        path = files / f"tilt-{tilt}.json"
        main(
            ["plan", str(files / "gear.toml"), "--head", str(head), "--scene"]
            + [str(files / "scene.toml"), "--visibility", "exact", "--allow-partial"]
            + ["-o", str(path)]
        )
        setups = json.loads(path.read_text())["setups"]
        chosen.append(
            next(
                s
                for s in setups
                if any(
                    (m["tooth"], m["flank"], m["section"]) == one_scan for m in s["measurements"]
                )
            )
        )
    base = json.loads(exact_plan.read_text())
    n = len(base["setups"])

    def constructed(order):
        doc = copy.deepcopy(base)
        for s in order:  # the complete plan, then the scan measured again by each setup
            doc["setups"].append({**copy.deepcopy(s), "setup": len(doc["setups"])})
        c = doc["totals"]["counts"]
        c["points"] = sum(len(s["measurements"]) for s in doc["setups"])
        c["scans"] = sum(len(s["scans"]) for s in doc["setups"])
        return doc

    rc, out, _ = verify(write(files, "swing-bad", constructed(chosen)), capsys)
    assert rc == 1, out
    lines = violation_lines(out)
    assert lines == [
        f"setup change {n} -> {n + 1}: clearance on the head index, retracted: "
        "collision (body / table)"
    ], out
    rc, out, _ = verify(write(files, "swing-good", constructed(chosen[::-1])), capsys)
    assert not [ln for ln in violation_lines(out) if ln.startswith(f"setup change {n} ")], out
