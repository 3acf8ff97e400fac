"""Benchmark and measurements of exact 3D visibility (issue 4, docs/exact-3d.md).

Default run: the Table 1 gear, all 30 teeth x 2 flanks x 8 sections x 40 points
(19 200 points) against all 720 PH10-type index positions, planned end to end
(points, windows, optimal plan) twice in the same process:

* baseline: collision-plane windows (``gearsight.sight.windows.compute_windows``);
* exact: 3D windows (``gearsight.sight.visibility.exact_windows``) in the default scene.

Before it, the default three-tooth plan (``gearsight plan
examples/smith-zheng-table1.toml``) is timed end to end as a user runs it, a new
process each, on collision planes and on exact 3D; after it, the exact windows
are computed a second time with the reference refinement
(``exact_windows(..., method="reference")``, the method before issue 16), the
baseline of the default ``"certified"`` refinement: wall and CPU time, ratios,
the work each does and the largest boundary difference.

Options (each adds a measurement; they take longer than the benchmark):

* ``--accuracy``: how good the paper's collision planes are, against the exact
  windows: the fractions of (point, index, omega) samples that they wrongly
  allow (dangerous) and wrongly forbid (lost), per head tilt A and by cause;
  and the check that the 3D predicate holds nowhere outside the superset.
* ``--calibrate``: mesh against analytic line of sight at every line-of-sight
  window boundary, for several chordal tolerances.
* ``--step``: the windows with a finer sampling step, against the default.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from machine import describe

ROOT = Path(__file__).resolve().parents[1]


def setup():
    from gearsight.geometry.points import PointSpec, inspection_points
    from gearsight.io.files import load_gear, load_head, load_probe

    gear = load_gear(ROOT / "examples" / "smith-zheng-table1.toml").gear
    probe = load_probe("typical-plt")
    index = load_head("ph10").positions
    pts = inspection_points(gear, PointSpec(teeth="all", sections=8, points_per_profile=40))
    return gear, probe, index, pts


def cli_plans(repeat: int = 2, base: str | None = None) -> None:
    """The default three-tooth plan end to end, planes against exact, best of ``repeat``.

    Each run is a new process, as a user runs it; CPU is the child's user + system
    time. With ``base`` (a git revision), the exact plan is also run on that
    revision's ``src`` (extracted with ``git archive`` into a temporary folder),
    alternating with the current one, and the two plan files are compared byte
    for byte: the before/after of a speed change, measured at the same load.
    """
    import os
    import resource
    import subprocess
    import sys
    import tempfile

    gear = str(ROOT / "examples" / "smith-zheng-table1.toml")
    print(f"machine: {describe()}")

    def children_cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    best, cpu, files = {}, {}, {}
    with tempfile.TemporaryDirectory() as d:
        srcs = {"planes": ROOT / "src", "exact": ROOT / "src"}
        if base is not None:
            old = Path(d) / "base"
            old.mkdir()
            tar = subprocess.run(
                ["git", "-C", str(ROOT), "archive", base, "src"], check=True, capture_output=True
            ).stdout
            subprocess.run(["tar", "-x", "-C", str(old)], input=tar, check=True)
            srcs[f"exact at {base}"] = old / "src"
        for _ in range(repeat):
            for name, src in srcs.items():
                vis = "planes" if name == "planes" else "exact"
                out = str(Path(d) / f"{name}.json")
                cmd = [sys.executable, "-m", "gearsight.cli", "plan", gear, "-o", out]
                cmd += ["--visibility", vis]
                env = dict(os.environ, PYTHONPATH=str(src))
                t, c = time.perf_counter(), children_cpu()
                subprocess.run(cmd, check=True, env=env, capture_output=True)
                best[name] = min(best.get(name, math.inf), time.perf_counter() - t)
                cpu[name] = min(cpu.get(name, math.inf), children_cpu() - c)
                files[name] = Path(out).read_bytes()
    print(
        f"default three-tooth plan, end to end (best of {repeat}): planes {best['planes']:.2f} s "
        f"wall, {cpu['planes']:.2f} s CPU; exact 3D {best['exact']:.2f} s wall, "
        f"{cpu['exact']:.2f} s CPU = {best['exact'] / best['planes']:.2f} x planes wall, "
        f"{cpu['exact'] / cpu['planes']:.2f} x CPU (target: exact <= 2 s)"
    )
    if base is not None:
        k = f"exact at {base}"
        print(
            f"the same exact plan at {base}: {best[k]:.2f} s wall, {cpu[k]:.2f} s CPU; now / then "
            f"{best['exact'] / best[k]:.2f} wall, {cpu['exact'] / cpu[k]:.2f} CPU; plan files "
            f"byte-identical: {files['exact'] == files[k]}"
        )
    print(f"load average after the CLI plans: {describe().rsplit(' ', 1)[-1]}")


def reference_baseline(ctx: dict) -> None:
    """The exact windows again with the reference refinement: time, CPU and agreement.

    ``method="reference"`` is the refinement before issue 16 (clearance bounds at
    every sub-grid sample, rays where the clearance is not certainly broken,
    every change bisected on the full predicate, each query's own mesh
    sectors); the benchmark's exact windows use the default, ``"certified"``.
    """
    from gearsight.io.scene_file import load_scene
    from gearsight.sight.scene import Scene
    from gearsight.sight.visibility import exact_windows

    gear, probe = ctx["gear"], ctx["probe"]
    scene = Scene(gear, probe, load_scene("default"))
    t = time.perf_counter()
    c = time.process_time()
    ref = exact_windows(gear, ctx["points"], ctx["index"], probe, scene, method="reference")
    dt, dc = time.perf_counter() - t, time.process_time() - c
    a, b = ref.windows.base, ctx["exact"].windows.base
    same = np.array_equal(a.offsets, b.offsets)
    diff = max(np.max(np.abs(a.start - b.start)), np.max(np.abs(a.end - b.end))) if same else None
    print(
        f"exact windows, reference refinement: {dt:.2f} s wall, {dc:.2f} s CPU; certified (the "
        f"default) {ctx['t_exact']:.2f} s wall, {ctx['c_exact']:.2f} s CPU = "
        f"{ctx['t_exact'] / dt:.2f} x wall, {ctx['c_exact'] / dc:.2f} x CPU; same arcs {same}, "
        f"largest boundary difference {diff:.2e} rad"
    )
    phases = ("los_s", "clearance_s", "bisect_s", "polish_s")
    print("  reference by phase (wall):", ", ".join(f"{k} {ref.stats[k]:.2f}" for k in phases))
    keys = ("clearance_bound_samples", "clearance_checked", "rays")
    print(
        "  work, reference -> certified:",
        ", ".join(f"{k} {ref.stats[k]} -> {ctx['exact'].stats[k]}" for k in keys),
    )


def benchmark() -> dict:
    t0 = time.perf_counter()
    from gearsight.io.scene_file import load_scene
    from gearsight.planning.plan import make_plan
    from gearsight.sight.scene import Scene
    from gearsight.sight.visibility import exact_windows
    from gearsight.sight.windows import compute_windows

    gear, probe, index, pts = setup()
    t_setup = time.perf_counter() - t0
    t = time.perf_counter()
    w = compute_windows(gear, pts, index, probe)
    t_w0 = time.perf_counter() - t
    t = time.perf_counter()
    p0 = make_plan(gear, pts, index, probe, windows=w)
    t_p0 = time.perf_counter() - t
    t = time.perf_counter()
    c = time.process_time()
    scene = Scene(gear, probe, load_scene("default"))
    ex = exact_windows(gear, pts, index, probe, scene)
    t_w1 = time.perf_counter() - t
    c_w1 = time.process_time() - c
    t = time.perf_counter()
    c = time.process_time()
    p1 = make_plan(gear, pts, index, probe, windows=ex.windows)
    t_p1 = time.perf_counter() - t
    c_p1 = time.process_time() - c
    t = time.perf_counter()
    from gearsight.io.output import to_json
    from gearsight.io.plan_out import plan_document, visibility_record
    from gearsight.planning.timing import MachineTimes

    doc = plan_document(p1, gear, "table1", pts, index, "ph10", probe, MachineTimes(), "default")
    doc["visibility"] = visibility_record(ex)
    t_doc = time.perf_counter() - t
    t = time.perf_counter()
    size = len(to_json(doc).encode())
    t_json = time.perf_counter() - t
    st = {k: v for k, v in ex.stats.items() if not isinstance(v, np.ndarray)}
    print(f"machine: {describe()}")
    print(f"workload: {len(pts)} points x {len(index)} index positions (Table 1, PH10-type)")
    print(f"setup (imports, points): {t_setup:.2f} s")
    print(
        f"baseline (collision planes): windows {t_w0:.2f} s + plan {t_p0:.2f} s = "
        f"{t_w0 + t_p0:.2f} s; {p0.counts['table_positions']} table positions, "
        f"{p0.totals['total']:.1f} s machine time, complete {p0.complete}"
    )
    print(
        f"exact 3D: windows {t_w1:.2f} s + plan {t_p1:.2f} s = {t_w1 + t_p1:.2f} s; "
        f"{p1.counts['table_positions']} table positions, {p1.totals['total']:.1f} s "
        f"machine time, complete {p1.complete}"
    )
    print(
        f"  CPU time of this process: windows {c_w1:.2f} s, plan {c_p1:.2f} s (the machine is "
        "shared: wall time above, CPU time here)"
    )
    phases = ("superset_s", "scene_build_s", "los_s", "clearance_s", "bisect_s", "polish_s")
    print("  exact windows by phase (wall):", ", ".join(f"{k} {ex.stats[k]:.2f}" for k in phases))
    print(
        f"  plan file: document {t_doc:.2f} s, JSON {t_json:.2f} s, {size / 1e6:.1f} MB "
        f"({sum(len(x.points) for x in p1.setups)} measurements)"
    )
    print(f"end to end with exact visibility: {t_setup + t_w1 + t_p1:.2f} s (target <= 5 s)")
    print(f"exact 3D against planes, windows + plan: {(t_w1 + t_p1) / (t_w0 + t_p0):.2f} x")
    print("exact-window statistics:", st)
    return {
        "gear": gear,
        "probe": probe,
        "index": index,
        "points": pts,
        "exact": ex,
        "cp": w,
        "scene": scene,
        "t_exact": t_w1,
        "c_exact": c_w1,
    }


# ---------------------------------------------------------------------------
# collision-plane accuracy


def accuracy(ctx: dict, grid_deg: float = 0.1, cause_samples: int = 20000) -> None:
    from gearsight.sight.probe import clear_of_plane
    from gearsight.sight.visibility import cause_names
    from gearsight.sight.windows import point_vectors

    ex, cp, index = ctx["exact"], ctx["cp"], ctx["index"]
    probe = ctx["probe"]
    w_ex, w_cp, w_sup = ex.windows.base, cp.base, ex.superset.base
    npc = ex.windows.n_point_classes
    omega = np.radians(np.arange(0.0, 360.0, grid_deg))
    rows = np.arange(w_ex.n_rows)
    ic_of = rows // npc
    from gearsight.sight.windows import _index_classes

    rep_a, _, _, _ = _index_classes(index)
    tilt = np.degrees(np.arccos(np.clip(-rep_a[:, 2], -1, 1)))
    n_ic = rep_a.shape[0]
    tot = {k: np.zeros(n_ic) for k in ("n", "cp", "ex", "danger", "lost")}
    rng = np.random.default_rng(1)
    d_pick, l_pick = [], []
    for c in range(0, rows.size, 400):
        r = rows[c : c + 400]
        m_ex = w_ex.contains(r[:, None], omega[None, :])
        m_cp = w_cp.contains(r[:, None], omega[None, :])
        dang = m_cp & ~m_ex
        lost = m_ex & ~m_cp
        for key, m in (("cp", m_cp), ("ex", m_ex), ("danger", dang), ("lost", lost)):
            np.add.at(tot[key], ic_of[r], m.sum(axis=1))
        np.add.at(tot["n"], ic_of[r], omega.size)
        for m, pick in ((dang, d_pick), (lost, l_pick)):
            rr, oo = np.nonzero(m)
            if rr.size:  # keep every sample: the causes are drawn uniformly below
                pick.append(np.stack([r[rr], omega[oo]], axis=1))
    n_all = tot["n"].sum()
    print(f"\ncollision planes vs exact windows, omega grid {grid_deg} deg, all rows:")
    print("| A (deg) | allowed by planes | allowed exactly | dangerous | lost |")
    print("|---:|---:|---:|---:|---:|")
    for i in np.argsort(tilt):
        n = tot["n"][i]
        print(
            f"| {tilt[i]:.1f} | {tot['cp'][i] / n:.4f} | {tot['ex'][i] / n:.4f} | "
            f"{tot['danger'][i] / n:.4f} | {tot['lost'][i] / n:.4f} |"
        )
    print(
        f"| all | {tot['cp'].sum() / n_all:.4f} | {tot['ex'].sum() / n_all:.4f} | "
        f"{tot['danger'].sum() / n_all:.4f} | {tot['lost'].sum() / n_all:.4f} |"
    )
    print(
        f"dangerous / allowed by planes = {tot['danger'].sum() / tot['cp'].sum():.4f}; "
        f"lost / allowed exactly = {tot['lost'].sum() / tot['ex'].sum():.4f}"
    )
    pred = ex.predicate
    if d_pick:
        d = np.concatenate(d_pick)
        d = d[rng.choice(d.shape[0], min(d.shape[0], cause_samples), replace=False)]
        r = d[:, 0].astype(int)
        c = pred.causes(r % npc, r // npc, d[:, 1])
        names = cause_names(c, pred.scene.part_names)
        u, cnt = np.unique(names, return_counts=True)
        print(f"causes of dangerous samples ({d.shape[0]} drawn uniformly; first failing):")
        for a, b in sorted(zip(cnt, u, strict=True), reverse=True):
            print(f"  {b}: {a / d.shape[0]:.3f}")
        print("| A (deg) | share | laser ray blocked | return ray blocked | clearance |")
        print("|---:|---:|---:|---:|---:|")
        ic = r // npc
        for i in np.argsort(tilt):
            sel = ic == i
            if sel.any():
                print(
                    f"| {tilt[i]:.1f} | {sel.mean():.3f} | {np.mean(c['beam'][sel] >= 0):.3f} | "
                    f"{np.mean(c['lens'][sel] >= 0):.3f} | {np.mean(~c['clearance'][sel]):.3f} |"
                )
    if l_pick:
        lo = np.concatenate(l_pick)
        lo = lo[rng.choice(lo.shape[0], min(lo.shape[0], cause_samples), replace=False)]
        r = lo[:, 0].astype(int)
        pc, ic = r % npc, r // npc
        from gearsight.sight.visibility import point_classes

        uniq, _ = point_classes(ctx["points"])
        pv = point_vectors(ctx["gear"], 1, uniq[:, 0], uniq[:, 1], uniq[:, 2])
        from gearsight.geometry.frames import rotate_z

        n_m = rotate_z(pv.normal[pc], lo[:, 1])
        c2 = rotate_z(pv.n_c2[pc], lo[:, 1])
        a, o = pred.a[ic], pred.o[ic]
        c = probe.collision
        p1 = clear_of_plane(n_m, a, o, c.c_a[0], c.c_o_max[0], c.c_o)
        p2b = -np.sum(a * c2, axis=1) > c.c_a[1]
        p2l = np.sum((c.c_o * o - a) * c2, axis=1) > c.c_o_max[1]
        print(f"collision-plane tests failing at lost samples ({lo.shape[0]} drawn uniformly):")
        print(f"  plane 1 (surface, margins c_a1/c_o1_max): {np.mean(~p1):.3f}")
        print(f"  plane 2, beam (c_a2): {np.mean(~p2b):.3f}")
        print(f"  plane 2, lens (c_o2_max): {np.mean(~p2l):.3f}")
    # the superset: nothing measurable outside it
    sub = rng.choice(w_sup.n_rows, 600, replace=False)
    om = np.radians(np.arange(0.0, 360.0, 1.0))
    outside = ~w_sup.contains(sub[:, None], om[None, :])
    rr, oo = np.nonzero(outside)
    pc, ic = sub[rr] % npc, sub[rr] // npc
    from gearsight.sight.probe import orientation_angles

    p, nrm, ref, a_g, o_g = pred._poses(pc, ic, om[oo])
    al, ph = orientation_angles(nrm, a_g, o_g)
    in_region = probe.region.contains(al, ph)
    cand = np.nonzero(in_region)[0]
    hit = pred(pc[cand], ic[cand], om[oo][cand])
    print(
        f"\nsuperset check: {rr.size} samples outside the superset (600 rows, 1 deg), "
        f"{cand.size} in the allowable region, {int(hit.sum())} clear in 3D"
    )


# ---------------------------------------------------------------------------
# mesh against analytic oracle


#: (chordal tolerance mm, edge share) pairs of the calibration table in docs/exact-3d.md.
CALIBRATION = (
    (4e-3, 0.1),
    (2e-3, 0.1),
    (1e-3, 1.0),
    (1e-3, 0.1),
    (1e-3, 0.05),
    (5e-4, 1.0),
    (5e-4, 0.1),
    (5e-4, 0.05),
    (2.5e-4, 1.0),
    (2.5e-4, 0.1),
    (2.5e-4, 0.05),
    (1.5e-4, 1.0),
)


def calibrate(ctx: dict, tolerances=CALIBRATION) -> None:
    from gearsight.geometry.flank import flank_surface
    from gearsight.io.scene_file import load_scene
    from gearsight.sight.scene import Scene
    from gearsight.sight.visibility import PosePredicate, point_classes
    from gearsight.sight.windows import _index_classes

    gear, probe, index = ctx["gear"], ctx["probe"], ctx["index"]
    sup = ctx["exact"].superset
    uniq, _ = point_classes(ctx["points"])
    surf = flank_surface(gear, 1, uniq[:, 0], uniq[:, 1], uniq[:, 2])
    ra, ro, _, _ = _index_classes(index)
    b = sup.base
    row = np.repeat(np.arange(b.n_rows), b.counts)
    step = math.radians(0.25)
    k = np.maximum(1, np.ceil((b.end - b.start) / step).astype(int))
    arc = np.repeat(np.arange(b.start.size), k + 1)
    jj = np.arange(arc.size) - np.concatenate([[0], np.cumsum(k + 1)])[arc]
    om = b.start[arc] + (b.end - b.start)[arc] * jj / k[arc]
    pc, ic = row[arc] % sup.n_point_classes, row[arc] // sup.n_point_classes
    same_arc = np.r_[arc[1:] == arc[:-1], False]
    win = math.radians(0.05)
    print("\nline-of-sight boundaries, mesh against the analytic oracle (0.25 deg isolation):")
    print(
        "| tolerance (mm) | edge share | faces | boundaries | shift median (deg) | p99 | max "
        "| > 0.01 deg | not within 0.05 deg |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    import functools

    import gearsight.sight.scene as scene_mod
    from gearsight.geometry.solid_mesh import gear_mesh

    for tol, share in tolerances:
        scene_mod.gear_mesh = functools.partial(gear_mesh, edge_share=share)
        sc = Scene(gear, probe, load_scene().with_check(chordal_tolerance=tol))
        pred = PosePredicate(sc, surf.position, surf.normal, ra, ro)
        shifts, lost = [], 0
        for ray in ("beam", "lens"):
            v = np.concatenate(
                [
                    ~pred.ray_clear(ray, pc[c : c + 400000], ic[c : c + 400000], om[c : c + 400000])
                    for c in range(0, om.size, 400000)
                ]
            )
            ch = np.nonzero(same_arc & (v != np.r_[v[1:], v[0]]))[0]
            lo, hi, vlo = om[ch].copy(), om[ch + 1].copy(), v[ch]
            for _ in range(25):
                mid = 0.5 * (lo + hi)
                s = ~pred.ray_clear(ray, pc[ch], ic[ch], mid) == vlo
                lo, hi = np.where(s, mid, lo), np.where(s, hi, mid)
            wm = 0.5 * (lo + hi)
            a_lo = pred.ray_clear(ray, pc[ch], ic[ch], wm - win, analytic=True)
            a_hi = pred.ray_clear(ray, pc[ch], ic[ch], wm + win, analytic=True)
            found = a_lo != a_hi
            lo2, hi2 = wm - win, wm + win
            for _ in range(22):
                mid = 0.5 * (lo2 + hi2)
                s = pred.ray_clear(ray, pc[ch], ic[ch], mid, analytic=True) == a_lo
                lo2, hi2 = np.where(s, mid, lo2), np.where(s, hi2, mid)
            shifts.append(np.abs(0.5 * (lo2 + hi2) - wm)[found])
            lost += int(np.sum(~found))
        sh = np.degrees(np.concatenate(shifts))
        n_b = sh.size + lost
        print(
            f"| {tol:g} | {share:g} | {sc.solid.faces.shape[0]} | {n_b} | {np.median(sh):.5f} | "
            f"{np.percentile(sh, 99):.5f} | {sh.max():.5f} | {int(np.sum(sh > 0.01))} | {lost} |"
        )
    scene_mod.gear_mesh = gear_mesh


def finer_step(ctx: dict, step_deg: float = 0.25) -> None:
    from gearsight.sight.visibility import exact_windows

    ex = ctx["exact"]
    t = time.perf_counter()
    fine = exact_windows(
        ctx["gear"],
        ctx["points"],
        ctx["index"],
        ctx["probe"],
        ex.predicate.scene,
        step=math.radians(step_deg),
    )
    dt = time.perf_counter() - t
    omega = np.radians(np.arange(0.0, 360.0, 0.01))
    diff = 0
    rows_diff = 0
    for c in range(0, ex.windows.base.n_rows, 300):
        r = np.arange(c, min(c + 300, ex.windows.base.n_rows))
        a = ex.windows.base.contains(r[:, None], omega[None, :])
        b = fine.windows.base.contains(r[:, None], omega[None, :])
        diff += int(np.sum(a != b))
        rows_diff += int(np.sum(np.any(a != b, axis=1)))
    print(
        f"\nstep {step_deg} deg: {dt:.1f} s, {fine.stats['boundaries']} boundaries "
        f"(default: {ex.stats['boundaries']}); samples differing on a 0.01 deg grid: {diff} "
        f"in {rows_diff} rows"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--accuracy", action="store_true")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--step", action="store_true")
    ap.add_argument("--no-cli", action="store_true", help="skip the three-tooth CLI plans")
    ap.add_argument(
        "--base", metavar="REV", help="also run the CLI exact plan at this git revision"
    )
    ap.add_argument(
        "--cli-only", action="store_true", help="only the three-tooth CLI plans, then stop"
    )
    args = ap.parse_args()
    if not args.no_cli:
        cli_plans(base=args.base)
    if args.cli_only:
        return
    ctx = benchmark()
    reference_baseline(ctx)
    if args.accuracy:
        accuracy(ctx)
    if args.step:
        finer_step(ctx)
    if args.calibrate:
        calibrate(ctx)


if __name__ == "__main__":
    main()
