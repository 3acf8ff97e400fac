"""DMIS programs of line-scan (sweep) plans (``docs/dmis.md``, "Line-scanner sweeps").

The program of a fast plan (``conftest.line_plan``) is checked by the sweep
checker, read back twice (``parse_sweep_program`` and a grammar written
separately here) and compared line by line with the plan's own sweep
kinematics (``planning.sweeps.line_poses``); its approach and retract legs
are checked in the plan's scene.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from runner import run_cli

ROOT = Path(__file__).resolve().parents[1]
NUM = r"([-+]?\d+(?:\.\d*)?)"


@pytest.fixture(scope="module")
def program(line_plan, tmp_path_factory):
    d, gear, plan = line_plan
    out = tmp_path_factory.mktemp("sweepdmis") / "ls.dmi"
    rc, stdout, err = run_cli("export", plan, "--dmis", out)
    assert rc == 0, err
    assert "2 sweeps" in stdout
    from gearsight.io.files import load_gear
    from gearsight.io.sweep_plan_in import load_sweep_plan, sweeps_of

    doc = load_sweep_plan(plan)
    return out.read_text(encoding="ascii"), doc, sweeps_of(doc), load_gear(gear).gear


def test_the_program_passes_the_checker_and_has_the_golden_structure(program):
    from gearsight.outputs.dmis.sweeps import check_sweep_syntax

    text, doc, sweeps, _ = program
    assert check_sweep_syntax(text) == []
    majors = [ln.split("/")[0].split("=")[-1] for ln in _statements(text)]
    assert majors[:4] == ["DMISMN", "UNITS", "MODE", "ROTDEF"]
    assert majors[-2:] == ["SCNMOD", "ENDFIL"]
    # one block per sweep, in the plan's order, with this shape
    block = ["FEAT", "PATH", "FEDRAT", "ROTAB", "GOTO", "GOTO", "MEAS", "PAMEAS", "ENDMES",
             "GOTO", "OUTPUT"]  # fmt: skip
    starts = [i for i, m in enumerate(majors) if m == "FEAT"]
    assert len(starts) == len(sweeps) == 2
    for i in starts:
        assert majors[i : i + len(block)] == block
    assert majors.index("SCNMOD") < starts[0]
    assert majors.count("SNSDEF") == len({s.index for s in sweeps})
    assert all(len(ln) <= 80 for ln in text.splitlines()) and text.isascii()
    # every assumed form is named in the header comment
    from gearsight.outputs.dmis.sweeps import SWEEP_STATEMENTS, assumed_forms

    head = " ".join(ln[3:] for ln in text.split("UNITS/")[0].splitlines() if ln.startswith("$$"))
    forms = assumed_forms()
    assert len(forms) == sum(f.source == "assumed" for f in SWEEP_STATEMENTS.values())
    assert all(f in head for f in forms), head


def _statements(text):
    out, cur = [], ""
    for ln in text.splitlines():
        if ln.startswith("$$"):
            continue
        cur += ln[:-1] if ln.endswith("$") else ln
        if not ln.endswith("$"):
            out.append(cur)
            cur = ""
    return out


def _grammar(text):
    """The sweeps by a grammar written here: (path start, end, vector, lines, w0, w1, speed)."""
    got, table, speed, gotos = [], None, None, []
    for st in _statements(text):
        if m := re.fullmatch(rf"P\((\w+)\)=PATH/LINE,CART,{','.join([NUM] * 9)}", st):
            path = np.array([float(x) for x in m.groups()[1:]])
        elif m := re.fullmatch(rf"FEDRAT/SCNVEL,MMPS,{NUM}", st):
            speed = float(m.group(1))
        elif m := re.fullmatch(rf"ROTAB/RT\(RTAB\),ABSL,SHORT,{NUM}", st):
            table = math.radians(float(m.group(1)))
        elif m := re.fullmatch(rf"GOTO/{NUM},{NUM},{NUM}", st):
            gotos.append(np.array([float(x) for x in m.groups()]))
        elif m := re.fullmatch(r"MEAS/GSURF,F\((\w+)\),(\d+)", st):
            lines = int(m.group(2))
        elif m := re.fullmatch(rf"PAMEAS/P\((\w+)\),RT\(RTAB\),{NUM}", st):
            got.append((path[:3], path[3:6], path[6:], lines, table,
                        math.radians(float(m.group(2))), speed, gotos[-2], gotos[-1]))  # fmt: skip
    return got


def test_the_programs_motions_are_the_planned_sweeps(program):
    """Every line the program drives is the plan's line: emitter and table angle."""
    from gearsight.io.files import load_sensor
    from gearsight.outputs.dmis.sweeps import parse_sweep_program
    from gearsight.planning.sweeps import line_poses

    text, doc, sweeps, gear = program
    so = load_sensor(doc["probe"]).standoff
    parsed = parse_sweep_program(text)
    mine = _grammar(text)
    assert len(parsed) == len(mine) == len(sweeps)
    for p, g, s in zip(parsed, mine, sweeps, strict=True):
        omega, _, e_m = line_poses(gear, s)
        w, e = p.line_poses(so)
        assert p.lines == s.lines == g[3]
        assert np.max(np.abs(e - e_m)) < 1e-6  # mm
        d = (w - omega + math.pi) % (2 * math.pi) - math.pi
        assert np.max(np.abs(d)) < 1e-9  # rad
        assert np.allclose(-p.vector, s.a, atol=1e-8)
        assert abs(p.speed - s.speed) < 1e-6 and abs(g[6] - s.speed) < 1e-6
        # the independent grammar reads the same program
        assert np.allclose(g[0], p.start, atol=0) and np.allclose(g[1], p.end, atol=0)
        w0 = (g[4] - omega[0] + math.pi) % (2 * math.pi) - math.pi
        w1 = (g[5] - omega[-1] + math.pi) % (2 * math.pi) - math.pi
        assert abs(w0) < 1e-9 and abs(w1) < 1e-9
        # the density the plan promised: the lines are no farther apart than the speed allows
        step = abs(s.z_end - s.z_start) / (s.lines - 1)
        assert p.speed <= step * load_sensor(doc["probe"]).line_rate * (1 + 1e-9)


def test_approach_and_retract_are_along_the_beam_and_clear_in_the_scene(program):
    from gearsight.geometry.frames import rotate_z
    from gearsight.io.files import load_sensor
    from gearsight.io.scene_file import load_scene
    from gearsight.outputs.dmis.sweeps import parse_sweep_program
    from gearsight.sight.scene import Scene

    text, doc, sweeps, gear = program
    sensor = load_sensor(doc["probe"])
    spec = load_scene(doc["scene"])
    clearance = spec.check.retract
    scene = Scene(gear, sensor.probe, spec)
    for p, s in zip(parse_sweep_program(text), sweeps, strict=True):
        a = np.asarray(s.a)
        for goto, m, w in ((p.approach, p.start, p.omega_start), (p.retract, p.end, p.omega_end)):
            # the GOTO is the measuring point backed off by the clearance along -a (part frame)
            assert np.max(np.abs(goto - rotate_z(m - clearance * a, -w))) < 1e-6
            e_g = rotate_z(m - sensor.standoff * a, -w)
            a_g, o_g = rotate_z(a, -w), rotate_z(np.asarray(s.o), -w)
            ok = scene.clearance_ok(e_g[None], a_g[None], o_g[None], approach=clearance)
            assert bool(ok[0]), f"{p.label}: the approach/retract leg is not clear"
        assert np.max(np.abs(p.first_goto - rotate_z(p.start, -p.omega_start))) < 1e-6


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: re.sub(r"^PAMEAS/[^\n]*\n", "", t, count=1, flags=re.M), "has 0 PAMEAS"),
        (lambda t: t.replace("SCNMOD/ON\n", "", 1), "before SCNMOD/ON"),
        (lambda t: re.sub(r"OUTPUT/FA\(SW2\)\n", "", t), "never output"),
        (lambda t: t.replace("F(SW2)=FEAT/GSURF", "F(SW1)=FEAT/GSURF", 1), "defined twice"),
        (lambda t: t.replace("ENDFIL\n", ""), "no ENDFIL"),
        (lambda t: t.replace("MODE/PROG,MAN\n", "MODE/PROG,MAN\nSCAN/NOW\n", 1), "unknown"),
        (
            lambda t: re.sub(r"^RECALL/SA\(LS\d+\)\n", "", t, count=1, flags=re.M),
            "before it was recalled",
        ),
        (lambda t: t.replace("PAMEAS/P(SW2)", "PAMEAS/P(SW1)", 1), "in the block of SW2"),
        # the rules shared with the point checker (outputs/dmis/ledger.py)
        (lambda t: t.replace("F(SW1)", "F(SW1ABCDEFGHIJKLMNOP)"), "longer than 16"),
        (lambda t: t + "SCNMOD/OFF\n", "statement after ENDFIL"),
        (lambda t: t.replace("UNITS/", "DMISMN/'x',05.3\nUNITS/", 1), "not the first statement"),
        (lambda t: re.sub(r"^MEAS/GSURF[^\n]*\n", "", t, count=1, flags=re.M), "ENDMES without"),
        (lambda t: re.sub(r"^ENDMES\n", "", t, count=1, flags=re.M), "inside the MEAS block"),
        (lambda t: re.sub(r"^ENDMES\n(?![\s\S]*^ENDMES)", "", t, flags=re.M), "is not closed"),
        (
            lambda t: t.replace("OUTPUT/FA(SW1)", "OUTPUT/FA(SW2)", 1),
            "OUTPUT of FA(SW2) before it was measured",
        ),
    ],
)
def test_the_checker_finds_the_mistake(program, edit, message):
    from gearsight.outputs.dmis.sweeps import check_sweep_syntax

    bad = edit(program[0])
    assert bad != program[0]
    problems = check_sweep_syntax(bad)
    assert any(message in p for p in problems), problems


def test_every_sweep_form_is_in_the_docs():
    from gearsight.outputs.dmis.sweeps import SWEEP_STATEMENTS

    doc = (ROOT / "docs" / "dmis.md").read_text(encoding="utf-8")
    for kind, form in SWEEP_STATEMENTS.items():
        assert f"`{form.template}`" in doc, kind


def test_the_program_is_deterministic_and_follows_the_table_sign(line_plan, program, tmp_path):
    _, _, plan = line_plan
    out = tmp_path / "again.dmi"
    assert run_cli("export", plan, "--dmis", out)[0] == 0
    assert out.read_text(encoding="ascii") == program[0]
    cw = tmp_path / "cw.dmi"
    assert run_cli("export", plan, "--dmis", cw, "--table-sign", "cw")[0] == 0
    a = [float(x) for x in re.findall(r"ROTAB/RT\(RTAB\),ABSL,SHORT,(\S+)", program[0])]
    b = [float(x) for x in re.findall(r"ROTAB/RT\(RTAB\),ABSL,SHORT,(\S+)", cw.read_text())]
    assert np.allclose((np.array(a) + np.array(b)) % 360.0 % 359.999999, 0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--dmis", "x.txt"], "--dmis"),
        (["--dmis", "x.dmi", "--alignment-passes", "3"], "--alignment-passes"),
        (["--dmis", "x.dmi", "--dialect", "nope"], "--dialect"),
        (["--dmis", "x.dmi", "--clearance", "-1"], "--clearance"),
        (["--dmis", "x.dmi", "--approach", "x"], "--approach"),
        (["--qif", "x.xml"], "--qif"),
    ],
)
def test_bad_export_options_on_a_line_plan(line_plan, tmp_path, monkeypatch, args, field):
    monkeypatch.chdir(tmp_path)
    _, _, plan = line_plan
    rc, out, err = run_cli("export", plan, *args)
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"gearsight: error: {field}:"), err
    assert not any(tmp_path.iterdir())


def test_an_incomplete_line_plan_exports_with_exit_3(line_plan, tmp_path):
    _, gear, plan = line_plan
    doc = json.loads(plan.read_text(encoding="utf-8"))
    doc["unreachable"] = [{"tooth": 2, "flank": "right"}]
    (tmp_path / "gear.toml").write_bytes(gear.read_bytes())  # the plan names it beside itself
    p = tmp_path / "partial.json"
    p.write_text(json.dumps(doc), encoding="utf-8")
    rc, _, err = run_cli("export", p, "--dmis", tmp_path / "a.dmi")
    assert rc == 3 and "1 flank(s) unreachable" in err
    assert (
        "unreachable flanks, not in this program: tooth 2 right" in (tmp_path / "a.dmi").read_text()
    )
    assert run_cli("export", p, "--dmis", tmp_path / "b.dmi", "--allow-partial")[0] == 0


def test_the_dmis_package_checker_takes_sweep_programs(program):
    from gearsight.outputs.dmis import check_syntax

    text = program[0]
    assert check_syntax(text) == []
    bad = re.sub(r"^PAMEAS/[^\n]*\n", "", text, flags=re.M)
    assert any("has 0 PAMEAS" in p for p in check_syntax(bad))


def test_the_pcdmis_dialect_writes_signed_angles_that_read_back(line_plan, program, tmp_path):
    from gearsight.io.files import load_sensor
    from gearsight.outputs.dmis import PCDMIS_DIALECT
    from gearsight.outputs.dmis.sweeps import check_sweep_syntax, parse_sweep_program

    _, _, plan = line_plan
    out = tmp_path / "p.dmi"
    assert run_cli("export", plan, "--dmis", out, "--dialect", "pcdmis")[0] == 0
    text = out.read_text(encoding="ascii")
    assert check_sweep_syntax(text) == []
    angles = [float(x) for x in re.findall(r"(?:SHORT|RT\(RTAB\)),(-?[\d.]+)\n", text)]
    assert angles and all(-180.0 <= a < 180.0 for a in angles)
    so = load_sensor(program[1]["probe"]).standoff
    for p, q in zip(parse_sweep_program(text, PCDMIS_DIALECT), parse_sweep_program(program[0]),
                    strict=True):  # fmt: skip
        w1, e1 = p.line_poses(so)
        w2, e2 = q.line_poses(so)
        assert np.max(np.abs(e1 - e2)) == 0.0
        assert np.max(np.abs((w1 - w2 + math.pi) % (2 * math.pi) - math.pi)) < 1e-9
