"""Benchmark: writing and reading the plan file, row layout against the columnar layout.

Workload: the Table 1 gear, all 30 teeth (19 200 points), 720 index positions,
collision planes, default probe, machine and margins: one optimal plan, then
``plan.json`` and ``plan.csv`` written by ``write_plan_files`` in each layout
(the row layout is the baseline, timed in the same run) and read back with
``load_plan``. CPU time (``time.process_time``) and wall time are printed;
the machine is shared, so CPU time is the figure to compare.

    python benchmarks/bench_plan_io.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from gearsight.geometry.points import PointSpec, inspection_points
from gearsight.io.files import load_gear, load_head, load_machine, load_probe
from gearsight.io.plan_in import load_plan
from gearsight.io.plan_stream import write_plan_files
from gearsight.planning.plan import make_plan
from machine import describe

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"Machine: {describe()}")
    gf = load_gear(ROOT / "examples" / "smith-zheng-table1.toml")
    probe = load_probe("typical-plt")
    head = load_head("ph10")
    times, mname = load_machine("default")
    pts = inspection_points(gf.gear, PointSpec(teeth="all"))
    plan = make_plan(gf.gear, pts, head.positions, probe, times)
    args = (plan, gf.gear, gf.path, pts, head.positions, head.name, probe, times, mname)
    res = {}
    with tempfile.TemporaryDirectory() as d:
        for layout in ("rows", "columns") * a.repeat:
            folder = Path(d) / layout
            folder.mkdir(exist_ok=True)
            c0, w0 = time.process_time(), time.perf_counter()
            write_plan_files(folder, *args, layout=layout)
            c1, w1 = time.process_time(), time.perf_counter()
            doc = load_plan(folder / "plan.json")
            c2, w2 = time.process_time(), time.perf_counter()
            r = res.setdefault(layout, {"write": [], "read": [], "docs": None})
            r["write"].append((c1 - c0, w1 - w0))
            r["read"].append((c2 - c1, w2 - w1))
            r["mb"] = (folder / "plan.json").stat().st_size / 2**20
            r["csv"] = (folder / "plan.csv").read_bytes()
            r["docs"] = doc
    base = res["rows"]
    print(f"\n{len(pts)} measurements; best of {a.repeat}; ratios to the row layout\n")
    print(
        "| layout | plan.json (MB) | write CPU (s) | write wall (s) | read CPU (s) "
        "| ratio size | ratio write CPU | ratio read CPU |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for layout, r in res.items():
        wc, ww = min(r["write"])
        rc, _ = min(r["read"])
        print(
            f"| {layout} | {r['mb']:.2f} | {wc:.2f} | {ww:.2f} | {rc:.2f} "
            f"| {r['mb'] / base['mb']:.3f} | {wc / min(base['write'])[0]:.3f} "
            f"| {rc / min(base['read'])[0]:.3f} |"
        )
    same = res["columns"]["docs"] == base["docs"] and res["columns"]["csv"] == base["csv"]
    print(f"\ncolumns read back as the row document and the same plan.csv: {same}")
    print(f"Machine at the end: {describe()}")


if __name__ == "__main__":
    main()
