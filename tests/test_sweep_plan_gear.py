"""The gear file a line-scan plan names: found from any folder, refused when changed or missing.

``plan`` records ``gear_file`` relative to the plan file's folder and the
SHA-256 of its bytes (``docs/formats.md``, "Line-scan plan file"). The tests
copy the session's small plan (``conftest.line_plan``) into folders of their
own and run the commands from yet another folder, as a user would.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from runner import run_cli


def _copy(line_plan, dest: Path, gear: bool = True) -> Path:
    """The plan (and its gear file, beside it as planned) copied into ``dest``; the plan path."""
    d, gear_path, plan = line_plan
    dest.mkdir(parents=True)
    shutil.copy(plan, dest / "ls.json")
    if gear:
        shutil.copy(gear_path, dest / "gear.toml")
    return dest / "ls.json"


def _commands(plan: Path, dev: Path, out: Path):
    """Each reading command on ``plan`` with the file it writes (verify writes none)."""
    return [
        (["export", plan, "--dmis", out / "ls.dmi"], out / "ls.dmi"),
        (["simulate", plan, "--deviations", dev, "-o", out / "c.csv"], out / "c.csv"),
        (["report", plan, "-o", out / "r.html"], out / "r.html"),
        (["verify", plan], None),
    ]


def test_the_plan_records_the_gear_beside_it_and_its_sha256(line_plan):
    _, gear, plan = line_plan
    doc = json.loads(plan.read_text(encoding="utf-8"))
    assert doc["gear_file"] == "gear.toml"  # planned with an absolute path, recorded relative
    assert doc["gear_file_sha256"] == hashlib.sha256(gear.read_bytes()).hexdigest()


def test_the_recorded_path_is_relative_to_the_plan_folder_whatever_the_cwd(tmp_path, monkeypatch):
    from gearsight.io.sweep_plan_in import gear_file_record

    (tmp_path / "gears").mkdir()
    (tmp_path / "plans" / "a").mkdir(parents=True)
    (tmp_path / "gears" / "g.toml").write_bytes(b"[gear]\n")
    want = hashlib.sha256(b"[gear]\n").hexdigest()
    seen = set()
    for cwd, gear, plan in [
        (tmp_path, "gears/g.toml", "plans/a/ls.json"),
        (tmp_path / "plans", "../gears/g.toml", "a/ls.json"),
        (tmp_path / "plans" / "a", tmp_path / "gears" / "g.toml", "ls.json"),
    ]:
        monkeypatch.chdir(cwd)
        rec = gear_file_record(gear, plan)
        assert rec["gear_file_sha256"] == want
        seen.add(rec["gear_file"])
    assert seen == {"../../gears/g.toml"}  # no absolute path, the same from every folder
    monkeypatch.chdir(tmp_path)
    assert gear_file_record("gears/g.toml", None)["gear_file"] == "gears/g.toml"  # stdout


def test_every_command_works_from_another_folder_on_a_moved_plan_folder(
    line_plan, tmp_path, monkeypatch
):
    d = line_plan[0]
    plan = _copy(line_plan, tmp_path / "moved" / "plans")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # neither the planning folder nor the plan's
    rel = Path("..") / "moved" / "plans" / "ls.json"
    assert (elsewhere / rel).resolve() == plan.resolve()
    for argv, out in _commands(rel, d / "dev.toml", elsewhere):
        rc, stdout, err = run_cli(*argv)
        assert rc == 0, (argv[0], err)
        assert out is None or out.stat().st_size > 0
        if argv[0] == "verify":
            assert "0 violation(s)" in stdout


def test_an_edited_gear_file_is_refused_in_one_line_with_no_output(
    line_plan, tmp_path, monkeypatch
):
    d = line_plan[0]
    plan = _copy(line_plan, tmp_path / "p")
    gear = tmp_path / "p" / "gear.toml"
    gear.write_bytes(gear.read_bytes() + b"# edited after planning\n")
    now = hashlib.sha256(gear.read_bytes()).hexdigest()
    monkeypatch.chdir(tmp_path)
    for argv, out in _commands(plan, d / "dev.toml", tmp_path):
        rc, stdout, err = run_cli(*argv)
        assert rc == 2 and stdout == "" and err.count("\n") == 1, (argv[0], err)
        assert err.startswith("gearsight: error: gear_file: "), err
        assert "changed since the plan was made (sha256 " in err and now in err, err
        assert out is None or not out.exists()


def test_a_missing_gear_file_is_refused_naming_both_places_tried(line_plan, tmp_path, monkeypatch):
    d = line_plan[0]
    plan = _copy(line_plan, tmp_path / "p", gear=False)
    (tmp_path / "run").mkdir()
    monkeypatch.chdir(tmp_path / "run")
    for argv, out in _commands(plan, d / "dev.toml", tmp_path):
        rc, stdout, err = run_cli(*argv)
        assert rc == 2 and stdout == "" and err.count("\n") == 1, (argv[0], err)
        assert err.startswith("gearsight: error: gear_file: gear.toml not found: tried "), err
        assert f"{tmp_path / 'p' / 'gear.toml'} (from the plan file's folder)" in err, err
        assert "and gear.toml (from the current folder)" in err, err
        assert out is None or not out.exists()


def test_an_older_plan_file_is_read_from_the_folder_it_was_made_in(
    line_plan, tmp_path, monkeypatch
):
    """No ``gear_file_sha256``, the path as given to ``plan``: read as before, unchecked."""
    plan = _copy(line_plan, tmp_path / "plans")
    doc = json.loads(plan.read_text(encoding="utf-8"))
    del doc["gear_file_sha256"]
    doc["gear_file"] = "gears/gear.toml"  # relative to where plan ran: tmp_path
    (tmp_path / "gears").mkdir()
    (tmp_path / "plans" / "gear.toml").rename(tmp_path / "gears" / "gear.toml")
    with open(tmp_path / "gears" / "gear.toml", "a", encoding="utf-8") as f:
        f.write("# an edit an older file cannot detect\n")
    plan.write_text(json.dumps(doc), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    rc, stdout, err = run_cli("export", plan, "--dmis", tmp_path / "ls.dmi")
    assert rc == 0 and "2 sweeps" in stdout, err


@pytest.mark.parametrize("bad", ["", "ABC", 7, "0" * 63, "G" * 64])
def test_a_malformed_recorded_sha256_is_one_line(line_plan, tmp_path, bad):
    plan = _copy(line_plan, tmp_path / "p")
    doc = json.loads(plan.read_text(encoding="utf-8"))
    doc["gear_file_sha256"] = bad
    plan.write_text(json.dumps(doc), encoding="utf-8")
    rc, stdout, err = run_cli("export", plan, "--dmis", tmp_path / "ls.dmi")
    assert rc == 2 and stdout == "" and err.count("\n") == 1, err
    assert err.startswith("gearsight: error: gear_file_sha256: must be 64 lowercase hex"), err
    assert not (tmp_path / "ls.dmi").exists()


def test_a_point_plan_needs_no_gear_file(tmp_path, monkeypatch):
    """A point plan embeds the gear's parameters: moved without its gear file, it still runs."""
    import math

    import numpy as np

    from gearsight.geometry.gear import gear_from_iso21771
    from gearsight.geometry.points import PointSpec, inspection_points
    from gearsight.io.files import load_head, load_probe
    from gearsight.io.plan_out import plan_document, write_plan
    from gearsight.planning.plan import make_plan
    from gearsight.planning.timing import MachineTimes

    g = gear_from_iso21771(
        teeth=12, normal_module=3.0, normal_pressure_angle=math.radians(20),
        helix_angle=math.radians(20), hand="right", profile_shift=0.3, face_width=20.0,
    )  # fmt: skip
    head = load_head("ph10").positions
    keep = np.nonzero(
        np.isclose(np.degrees(head.A) % 15, 0) & np.isclose(np.degrees(head.B) % 30, 0)
    )[0]
    index, probe = head.subset(keep), load_probe("typical-plt")
    roll = (2.5 / g.base_radius, g.tip_roll - 0.4 / g.base_radius)
    spec = PointSpec(teeth=[1], sections=[10.0], points_per_profile=5, start_roll=roll[0],
                     end_roll=roll[1])  # fmt: skip
    pts = inspection_points(g, spec)
    plan = make_plan(g, pts, index, probe, MachineTimes())
    assert plan.complete
    doc = plan_document(plan, g, "gear.toml", pts, index, "ph10", probe, MachineTimes(), "default")
    (tmp_path / "p").mkdir()
    write_plan(doc, tmp_path / "p" / "plan.json")
    monkeypatch.chdir(tmp_path)  # no gear.toml here nor beside the plan
    rc, stdout, err = run_cli("export", "p/plan.json", "--dmis", "p.dmi")
    assert rc == 0 and (tmp_path / "p.dmi").stat().st_size > 0, err
