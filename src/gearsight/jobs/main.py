"""The main job: everything gearsight does for one gear, written into a folder."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import TextIO

import numpy as np

from gearsight.io.files import load_gear, load_head, load_machine, load_probe
from gearsight.io.output import atomic_write, points_csv, points_records, to_json
from gearsight.sight.arcs import intersect_rows
from gearsight.sight.windows import compute_windows


def constant_omega_report(points, windows, index) -> list[dict]:
    """For each index position and scan, the table angles that serve the whole scan."""
    out = []
    scan_rows = [np.nonzero(points.scan == s)[0] for s in range(points.scans.shape[0])]
    for i in range(len(index)):
        iv = windows.for_index(i)
        common = intersect_rows(iv, scan_rows)
        for s, (tooth, flank, section) in enumerate(points.scans):
            arcs = common.row(s)
            out.append(
                {
                    "index": i,
                    "tooth": int(tooth),
                    "flank": "right" if flank == 1 else "left",
                    "section": int(section),
                    "empty_points": int(np.sum(iv.counts[scan_rows[s]] == 0)),
                    "constant_omega": [[round(float(a), 12), round(float(b), 12)] for a, b in arcs],
                }
            )
    return out


def run_main_job(gear_path: str, out: Path, log: TextIO) -> None:
    """Run the main job on a gear file and write its results into ``out``.

    1. Inspection points of the file's ``[points]`` selection.
    2. The paper's Figs 14-15 experiment: windows from the two index positions
       and the constant table angles per profile.
    3. The plan of every tooth with the PH10-type head: the optimal plan and
       the paper's method side by side, first on the collision-plane windows
       and then on the exact 3D windows (3D libraries that fail to load stop
       the job: there is no fallback to the planes). Every plan is checked by
       ``gearsight verify`` (``verify.txt``); ``plan-planes.json`` records its
       result as its ``verification``. The plan file, its
       CSV, the DMIS program and the HTML report are those of the exact plan;
       ``plan-planes.json`` keeps the collision-plane plan for comparison.
    4. A simulated measurement of the optimal plan with the deviations of
       ``examples/deviations-example.toml`` and its ISO 1328-1 evaluation.
    5. The same flanks planned with the default line scanner beside the point
       laser's exact plan (``sensor-comparison.json``, a line in
       ``plan-summary.txt``): machine time, coverage, predicted uncertainty.
    6. The clipped/exact path cost ratio on the paper's random example
       (Figs 3-4) and on real windows.
    7. Figures: geometry (Figs 12-13), allowable region (Fig. 10), windows
       (Figs 14-15), path examples (Figs 3-4).
    """
    from gearsight.geometry.points import PointSpec, inspection_points
    from gearsight.io.plan_out import comparison_record, plan_document, write_plan
    from gearsight.outputs import plots
    from gearsight.outputs.plots.path import plot_path_example
    from gearsight.outputs.summary import print_evaluation_summary, print_summary
    from gearsight.planning.margins import Margins, erode_windows, tighten_probe
    from gearsight.planning.path import box_constrained_path, paper_path, path_cost, random_windows
    from gearsight.planning.plan import PlanOptions, check_plan, clipped_vs_exact, make_plan
    from gearsight.sight.scene import require_3d

    require_3d()  # before any output: the job's plan is exact, with no fallback to the planes
    gf = load_gear(gear_path)
    probe = load_probe("typical-plt")
    times, machine_name = load_machine("default")
    pts = inspection_points(gf.gear, gf.points)
    atomic_write(out / "points.json", to_json({"points": points_records(pts)}))
    atomic_write(out / "points.csv", points_csv(pts))
    log.write(f"gear: {gf.gear.name}  ({len(pts)} inspection points in the file's selection)\n")

    # -- the paper's Figs 14 and 15
    figs = load_head("smith-zheng-fig14-15")
    w = compute_windows(gf.gear, pts, figs.positions, probe)
    report = constant_omega_report(pts, w, figs.positions)
    atomic_write(out / "fig14-15-constant-omega.json", to_json(report))
    for i, label in enumerate(("Fig. 14", "Fig. 15")):
        iv = w.for_index(i)
        rows = [r for r in report if r["index"] == i]
        ok = sum(1 for r in rows if r["constant_omega"])
        log.write(
            f"{label} index a={figs.positions.a[i].round(3).tolist()} "
            f"o={figs.positions.o[i].round(3).tolist()}: points with empty window "
            f"{int(np.sum(iv.counts == 0))}/{len(pts)}; "
            f"profiles with a constant omega {ok}/{len(rows)}\n"
        )
        for r in rows:
            if r["tooth"] == pts.scans[0, 0] and r["section"] == 0:
                arcs = ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in r["constant_omega"]) or "none"
                log.write(
                    f"    tooth {r['tooth']} {r['flank']:5s} section 0: omega in {arcs} rad\n"
                )
        plots.save(
            plots.plot_windows_vs_roll(pts, iv, title=f"{gf.gear.name}, {label} index position"),
            out / f"fig{14 + i}-windows.png",
        )
    fig_plan = make_plan(gf.gear, pts, figs.positions, probe, times, PlanOptions(), windows=w)
    log.write(
        f"optimal plan with only the Figs 14/15 positions: "
        f"{fig_plan.counts['head_indexes']} index position(s), "
        f"{fig_plan.counts['table_positions']} table positions for {len(pts.scans)} profiles\n"
    )

    # -- the plan of every tooth with the PH10-type head: collision planes, then exact 3D
    head = load_head("ph10")
    spec_all = PointSpec(**{**gf.points.__dict__, "teeth": "all"})
    all_pts = inspection_points(gf.gear, spec_all)
    margins = Margins()  # the plan job's default margins (gearsight.planning.margins)
    probe_m = tighten_probe(probe, margins.angle)
    wa = compute_windows(gf.gear, all_pts, head.positions, probe_m)

    def plan_both(windows, positions=head.positions, scene=None):
        return {
            m: make_plan(
                gf.gear,
                all_pts,
                positions,
                probe,
                times,
                PlanOptions(method=m, margins=margins),
                windows=windows,
                scene=scene,
            )
            for m in ("optimal", "paper")
        }

    plans = plan_both(wa)
    for m, p in plans.items():
        problems = check_plan(gf.gear, all_pts, head.positions, probe, p)
        if problems:
            raise RuntimeError(f"{m} plan failed its re-check: {problems[:3]}")

    def documents(plans, visibility=None, positions=head.positions):
        docs = {}
        for m, p in plans.items():
            cmp_ = comparison_record(plans["paper" if m == "optimal" else "optimal"])
            docs[m] = plan_document(
                p,
                gf.gear,
                gf.path,
                all_pts,
                positions,
                head.name,
                probe,
                times,
                machine_name,
                cmp_,
            )
            if visibility is not None:
                docs[m]["visibility"] = visibility
        return docs

    docs = documents(plans)
    # exact 3D windows; 3D libraries that do not load stop the job (one line, exit 2)
    from gearsight.io.plan_out import name_unreachable_in_3d, visibility_record
    from gearsight.jobs.perturb import PerturbBounds, worst_case
    from gearsight.jobs.plan import choose_mount, job_windows, mount_record
    from gearsight.jobs.verify import record_of, verify_plan

    # the probe mount is free: plan on every mount roll of the head, keep the best
    tried = {}
    for roll, positions in head.head.mounts().items():
        _, exact = job_windows(gf.gear, all_pts, positions, probe_m, "exact", "default")
        exact_plans = plan_both(exact.windows, positions, exact.predicate.scene)
        name_unreachable_in_3d(
            erode_windows(exact.windows, margins.table_angle), exact_plans.values()
        )
        tried[roll] = (positions, exact, exact_plans)
        o = exact_plans["optimal"]
        log.write(
            f"exact 3D, probe roll {np.degrees(roll):g} deg: {o.counts['table_positions']} table "
            f"positions, {o.totals['total']:.1f} s total, {len(o.unreachable)} unreachable\n"
        )
    roll = choose_mount({r: v[2]["optimal"] for r, v in tried.items()})
    positions, exact, exact_plans = tried[roll]
    planes_docs = docs
    docs = documents(exact_plans, visibility_record(exact), positions)
    for d in docs.values():
        d["head"]["mount"] = mount_record(roll, {r: v[2][d["method"]] for r, v in tried.items()})
    verdicts = io.StringIO()
    for name, doc in (
        ("plan.json (optimal, exact 3D)", docs["optimal"]),
        ("plan-paper.json (paper's method, exact 3D)", docs["paper"]),
        ("plan-planes.json (optimal, collision planes)", planes_docs["optimal"]),
    ):
        violations, checked = verify_plan(json.loads(to_json(doc)))
        kinds = checked.kinds()
        verdicts.write(f"gearsight verify {name}: {len(violations)} violation(s)")
        verdicts.write(f" {dict(sorted(kinds.items()))}\n" if violations else "\n")
        for v in violations[:5]:
            verdicts.write(f"    {v}\n")
    # the chosen plan under the set-up errors of verify --perturb (table +-delta_omega among them)
    _, pchecked = verify_plan(json.loads(to_json(docs["optimal"])), perturb=PerturbBounds())
    worst = worst_case(pchecked.perturbation)
    line = (
        f"gearsight verify --perturb plan.json: {len(pchecked.perturbation)} cases, worst "
        f"{worst.name if worst else '-'} with {len(worst.violations) if worst else 0} "
        "violation(s)\n"
    )
    verdicts.write(line)
    # the planes plan records its verification (docs/formats.md)
    planes_docs["optimal"]["verification"] = record_of(violations, checked, "gearsight main")
    atomic_write(out / "plan-planes.json", to_json(planes_docs["optimal"]))
    atomic_write(out / "verify.txt", verdicts.getvalue())
    log.write(verdicts.getvalue())
    write_plan(docs["optimal"], out / "plan.json")
    atomic_write(out / "plan-paper.json", to_json(docs["paper"]))
    from gearsight.outputs.dmis import DEFAULT_DIALECT, ExportOptions, build_program, check_syntax

    program = build_program(
        json.loads(to_json(docs["optimal"])), DEFAULT_DIALECT, ExportOptions(clearance_mm=10.0)
    )
    problems = check_syntax(program.text, DEFAULT_DIALECT)
    if problems:
        raise RuntimeError(f"DMIS writer produced an invalid program: {problems[0]}")
    atomic_write(out / "plan.dms", program.text)
    from gearsight.outputs.qif import qif_plan, qif_results

    atomic_write(out / "plan.qif", qif_plan(json.loads(to_json(docs["optimal"]))))
    from gearsight.outputs.report import write_report

    write_report(str(out / "plan.json"), out / "report.html", None)
    log.write(f"HTML report: {out}/report.html\n")

    # -- simulated measurement with known deviations, then the ISO 1328-1 evaluation
    from gearsight.jobs.measurement import evaluate_measurement, simulate_plan
    from gearsight.outputs.plots.evaluation import report_html

    deviations = Path(__file__).resolve().parents[3] / "examples" / "deviations-example.toml"
    if deviations.exists():  # not when installed without the examples
        measured = out / "measured.csv"
        atomic_write(measured, simulate_plan(out / "plan.json", deviations))
        ev, eval_doc = evaluate_measurement(gear_path, measured)
        atomic_write(out / "eval.json", to_json(eval_doc))
        atomic_write(out / "eval.html", report_html(ev, eval_doc))
        atomic_write(out / "results.qif", qif_results(ev, eval_doc))
        print_evaluation_summary(ev, log)
    log.write(f"DMIS program: {out}/plan.dms ({program.text.count(chr(10))} lines)\n")
    # -- the same flanks with the default line scanner, side by side with the point laser
    from dataclasses import replace

    from gearsight.jobs.sensor_comparison import compare_sensors, comparison_lines

    cmp_rec = compare_sensors(
        replace(gf, points=spec_all), docs["optimal"], head.head.mounts(), head.name, times
    )
    atomic_write(out / "sensor-comparison.json", to_json(cmp_rec))
    buf = io.StringIO()
    print_summary({f"{m} (planes)": p for m, p in plans.items()}, buf)
    print_summary({f"{m} (exact 3D)": p for m, p in exact_plans.items()}, buf)
    buf.write(comparison_lines(cmp_rec))
    atomic_write(out / "plan-summary.txt", buf.getvalue())
    log.write(buf.getvalue())

    # -- clipped vs exact smooth paths
    ratios = {}
    for name, (cw, cv) in {"fig3": (10.0, 1.0), "fig4": (1.0, 10.0)}.items():
        v, rho = random_windows(20, 2001)
        clipped = paper_path(v, rho, cw, cv)
        exact = box_constrained_path(v, v - rho, v + rho, cw, cv)
        r_rand = clipped.cost / float(path_cost(exact.omega, v, cw, cv))
        i_used = plans["paper"].setups[0].index if plans["paper"].setups else 0
        real = clipped_vs_exact(all_pts, wa.for_index(i_used), cw, cv)
        ratios[name] = {
            "c_omega": cw,
            "c_v": cv,
            "random_example_ratio": round(r_rand, 6),
            "real_windows_index": int(i_used),
            "real_windows_scans": int(real.size),
            "real_windows_ratio_median": round(float(np.median(real)), 6) if real.size else None,
            "real_windows_ratio_max": round(float(np.max(real)), 6) if real.size else None,
        }
        plots.save(plot_path_example(v, rho, cw, cv), out / f"{name}-path.png")
    atomic_write(out / "path-cost-ratios.json", json.dumps(ratios, indent=1) + "\n")
    log.write("clipped/exact path cost J ratio: " + json.dumps(ratios) + "\n")

    plots.save(plots.plot_gear_geometry(gf.gear, pts, view="top"), out / "fig12-top.png")
    plots.save(plots.plot_gear_geometry(gf.gear, pts, view="front"), out / "fig13-front.png")
    plots.save(plots.plot_allowable_region(probe), out / "fig10-region.png")
    log.write(f"results written to {out}/\n")
