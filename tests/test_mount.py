"""The probe mount roll as a decision of the planner (issue 15).

Constructed cases where the best mount is known: a horizontal beam at a spur
gear has its incidence plane horizontal, so the triangulation-plane angle phi
is 0 or 180 deg with the probe at roll 0 (o horizontal) and +-90 deg with the
probe at roll +-90 (o vertical). A region that allows only |phi| near 0 is
served by roll 0 alone; one that allows only |phi| near 90 deg by +-90 alone.
"""

import json
import math

import pytest

from cases import coarse_scene
from gearsight.cli import main
from gearsight.io.files import load_head
from gearsight.jobs.plan import choose_mount

GEAR = """
[gear]
name = "spur 30"
parameter_set = "iso21771"
teeth = 30
normal_module = 4.0
normal_pressure_angle_deg = 20.0
helix_angle_deg = 0.0
hand = "spur"
profile_shift = 0.0
face_width = 20.0

[points]
teeth = [1, 2]
flanks = ["right", "left"]
sections = 2
points_per_profile = 5
"""

HEAD = """
[head]
name = "horizontal beam"
a_step_deg = 7.5
a_min_deg = 90.0
a_max_deg = 90.0
b_step_deg = 7.5
b_min_deg = -180.0
b_max_deg = 180.0
probe_rolls_deg = [90.0, 0.0, -90.0]
"""

PROBE = """
[probe]
name = "phi-limited"
standoff_mm = 50.0
measuring_range_mm = 10.0
triangulation_angle_deg = 20.0

[probe.region]
alpha1_max_deg = 70.0
phi2_max_deg = {phi2}
alpha2_max_deg = 0.0
phi3_max_deg = {phi3}
alpha3_min_deg = 0.0
alpha3_max_deg = 89.0

[probe.collision]
c_a1 = 0.17
c_a2 = 0.02
c_o1_max = 0.10
c_o2_max = 0.02
"""


def plan(tmp_path, phi2, phi3, *extra):
    (tmp_path / "gear.toml").write_text(GEAR)
    (tmp_path / "head.toml").write_text(HEAD)
    (tmp_path / "probe.toml").write_text(PROBE.format(phi2=phi2, phi3=phi3))
    out = tmp_path / "plan.json"
    rc = main(
        [
            "plan",
            str(tmp_path / "gear.toml"),
            "--head",
            str(tmp_path / "head.toml"),
            "--probe",
            str(tmp_path / "probe.toml"),
            "--allow-partial",
            "-o",
            str(out),
            *extra,
        ]
    )
    assert rc == 0
    return json.loads(out.read_text())


def by_roll(doc):
    return {c["probe_roll_deg"]: c for c in doc["head"]["mount"]["candidates"]}


def test_a_region_of_small_phi_chooses_roll_0(tmp_path):
    doc = plan(tmp_path, 20.0, 0.0)  # forbidden: |phi| > 20 deg at any incidence
    mount = doc["head"]["mount"]
    assert mount["probe_roll_deg"] == 0.0
    c = by_roll(doc)
    assert c[0.0]["unreachable_points"] < c[90.0]["unreachable_points"]
    assert c[90.0]["table_positions"] == c[-90.0]["table_positions"] == 0
    o = doc["setups"][0]["head"]["o"]
    assert abs(o[2]) < 1e-9  # o horizontal


def test_a_region_of_phi_near_90_chooses_a_roll_of_90(tmp_path):
    doc = plan(tmp_path, 110.0, 70.0)  # allowed: 70 <= |phi| <= 110 deg only
    mount = doc["head"]["mount"]
    assert abs(mount["probe_roll_deg"]) == 90.0
    c = by_roll(doc)
    assert c[0.0]["table_positions"] == 0
    assert c[90.0]["complete"] or c[-90.0]["complete"]
    assert mount["reason"].startswith("complete")
    o = doc["setups"][0]["head"]["o"]
    assert abs(abs(o[2]) - 1.0) < 1e-9  # o vertical


def test_a_fixed_mount_is_planned_alone(tmp_path):
    doc = plan(tmp_path, 110.0, 70.0, "--probe-roll", "0")
    assert [c["probe_roll_deg"] for c in doc["head"]["mount"]["candidates"]] == [0.0]
    assert doc["head"]["mount"]["reason"] == "the only mount offered"
    assert doc["complete"] is False and doc["setups"] == []


def test_choose_mount_prefers_complete_then_fast():
    class P:
        def __init__(self, n_unreach, total):
            self.unreachable = [None] * n_unreach
            self.totals = {"total": total}

    assert choose_mount({0.0: P(1, 10.0), 1.0: P(0, 50.0), 2.0: P(0, 40.0)}) == 2.0
    assert choose_mount({0.0: P(0, 40.0), 1.0: P(0, 40.0)}) == 0.0


def test_the_presets_offer_0_and_plus_minus_90():
    head = load_head("ph10").head
    assert sorted(math.degrees(r) for r in head.probe_rolls) == [-90.0, 0.0, 90.0]
    assert list(head.mounts(math.radians(90.0))) == [pytest.approx(math.pi / 2)]


@pytest.mark.parametrize("bad", ["[]", "[0, 0]", "['x']", "[400]"])
def test_bad_mount_rolls_are_refused(tmp_path, capsys, bad):
    (tmp_path / "gear.toml").write_text(GEAR)
    (tmp_path / "head.toml").write_text(HEAD.replace("[90.0, 0.0, -90.0]", bad))
    rc = main(["plan", str(tmp_path / "gear.toml"), "--head", str(tmp_path / "head.toml")])
    assert rc == 2
    assert "probe_rolls_deg" in capsys.readouterr().err


def test_a_60_deg_incidence_limit_gives_a_complete_verified_plan_on_the_right_mount(
    tmp_path, capsys
):
    """Issue 15: with alpha1_max = 60 deg only a +-90 deg mount measures every point."""
    pytest.importorskip("fcl")
    import re
    from importlib import resources

    from conftest import TABLE1

    data = resources.files("gearsight") / "data"
    probe = (data / "probes/typical-plt.toml").read_text()
    probe60 = re.sub(r"alpha1_max_deg = 70\.0", "alpha1_max_deg = 60.0", probe)
    assert probe60 != probe
    (tmp_path / "probe60.toml").write_text(probe60)
    scene = (data / "scenes/default.toml").read_text()
    coarse = coarse_scene(scene)
    (tmp_path / "scene.toml").write_text(coarse)
    gear = open(TABLE1).read().split("[points]")[0] + GEAR.split("face_width = 20.0")[1]
    (tmp_path / "gear.toml").write_text(gear)
    out = tmp_path / "p60.json"
    args = ["--probe", str(tmp_path / "probe60.toml"), "--scene", str(tmp_path / "scene.toml")]
    rc = main(["plan", str(tmp_path / "gear.toml"), *args, "--visibility", "exact", "-o", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    c = by_roll(doc)
    assert not c[0.0]["complete"] and c[0.0]["unreachable_points"] > 0
    assert abs(doc["head"]["mount"]["probe_roll_deg"]) == 90.0 and doc["complete"]
    assert max(m["alpha"] for s in doc["setups"] for m in s["measurements"]) <= math.radians(59)
    capsys.readouterr()
    assert main(["verify", str(out), "--perturb"]) == 0
    assert "0 violation(s)" in capsys.readouterr().out
