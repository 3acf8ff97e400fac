"""The columnar plan layout (issue 16): the same document and CSV as the row layout."""

import json

import pytest

from gearsight.errors import InputError
from gearsight.io.output import to_json
from gearsight.io.plan_columns import compact, compact_json, expand
from gearsight.io.plan_in import load_plan, parse_plan
from gearsight.io.plan_out import measurements_csv, plan_document, write_plan
from gearsight.io.plan_stream import write_plan_files

CASES = ["fixed", "paper", "rotary", "unreachable"]


def _case(kind):
    from gearsight.io.files import load_machine, load_probe
    from test_batch import _plan_case

    plan, gf, pts, idx, comparison = _plan_case(kind)
    times, mname = load_machine("default")
    return (plan, gf.gear, gf.path, pts, idx, "head name", load_probe("typical-plt"), times, mname)


@pytest.mark.parametrize("kind", CASES)
@pytest.mark.parametrize("column_chunk", [2, 65536])
def test_streamed_columns_read_back_as_the_row_document(tmp_path, kind, column_chunk, monkeypatch):
    import gearsight.io.plan_columns as C

    monkeypatch.setattr(C, "CHUNK", column_chunk)  # 2: each column formatted in pieces
    args = _case(kind)
    rows = plan_document(*args)
    files = write_plan_files(tmp_path, *args, layout="columns", chunk=3)
    text = (tmp_path / "plan.json").read_text()
    assert json.loads(text) == json.loads(compact_json(compact(rows)))  # same columns, one writer
    assert load_plan(tmp_path / "plan.json") == json.loads(to_json(rows))  # read as rows, exactly
    assert (tmp_path / "plan.csv").read_text() == measurements_csv(rows)  # same CSV bytes
    assert files["plan.json"]["bytes"] == len(text.encode())
    rows_bytes = len(to_json(rows).encode())
    assert len(text.encode()) < rows_bytes  # Table 1, all teeth: see benchmarks/bench_plan_io.py


def test_write_plan_columns_and_rows_read_alike(tmp_path):
    doc = plan_document(*_case("fixed"))
    write_plan(doc, tmp_path / "rows.json")
    write_plan(doc, tmp_path / "cols.json", layout="columns")
    assert load_plan(tmp_path / "cols.json") == load_plan(tmp_path / "rows.json")
    assert (tmp_path / "cols.csv").read_bytes() == (tmp_path / "rows.csv").read_bytes()
    # expanding rows is the identity; compact then expand gives the document back
    assert expand(json.loads(to_json(doc))) == json.loads(to_json(doc))
    assert to_json(expand(json.loads(compact_json(compact(doc))))) == to_json(doc)


def _columnar(kind="fixed"):
    return json.loads(compact_json(compact(plan_document(*_case(kind)))))


@pytest.mark.parametrize(
    "edit,field",
    [
        (lambda c: c.pop("phi"), "setups[0].measurements.phi"),
        (lambda c: c["position"].pop(), "setups[0].measurements.position"),
        (lambda c: c.__setitem__("count", -1), "setups[0].measurements.count"),
        (lambda c: c.__setitem__("layout", "rowz"), "setups[0].measurements.layout"),
        (lambda c: c["tooth"].__setitem__(0, 1.5), "setups[0].measurements.tooth"),
        (lambda c: c["flank"].__setitem__(0, 3), "setups[0].measurements.flank"),
        (lambda c: c.__setitem__("extra", [1]), "setups[0].measurements.extra"),
        (lambda c: c["z"].__setitem__(0, "1"), "setups[0].measurements.z"),
        (lambda c: c["time"].__setitem__(0, -1.0), "setups[0].measurements[0].time"),
    ],
)
def test_bad_columns_name_the_field(edit, field):
    doc = _columnar()
    edit(doc["setups"][0]["measurements"])
    with pytest.raises(InputError) as e:
        parse_plan(doc)
    assert e.value.field == field


def test_vectorised_rounding_is_pythons_round():
    import numpy as np

    from gearsight.io.plan_columns import round_half_even

    rng = np.random.default_rng(11)
    for nd in (6, 9, 12):
        k = rng.integers(-(10**6), 10**6, 4000) * 2 + 1
        ties = k / (2 * 10**nd)  # decimal ties, and the doubles either side of them
        values = [
            rng.normal(0, scale, 4000) for scale in (1e-9, 1e-6, 1e-3, 1.0, 300.0, 5000.0, 1e6)
        ]
        values += [ties, np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf), ties * 1e3]
        values += [np.array([0.0, -0.0, 1e300, -1e300, 5e-13, -5e-13, 2.5e-12, -2.5e-12])]
        for a in values:
            got = round_half_even(a, nd)
            ref = np.array([round(v, nd) for v in a.tolist()])
            assert np.array_equal(got, ref) and np.array_equal(np.signbit(got), np.signbit(ref))


def test_plan_command_writes_the_columnar_layout_that_reads_as_rows(tmp_path):
    from conftest import TABLE1
    from gearsight.cli import main

    base = ["plan", str(TABLE1), "--teeth", "1", "--probe-roll", "0", "--visibility", "planes"]
    assert main([*base, "-o", str(tmp_path / "rows.json")]) == 0
    assert main([*base, "--plan-layout", "columns", "-o", str(tmp_path / "cols.json")]) == 0
    cols = json.loads((tmp_path / "cols.json").read_text())
    assert all(s["measurements"]["layout"] == "columns" for s in cols["setups"])
    assert load_plan(tmp_path / "cols.json") == load_plan(tmp_path / "rows.json")
    assert (tmp_path / "cols.csv").read_bytes() == (tmp_path / "rows.csv").read_bytes()
