"""Planning time of the Table 1 gear with the line scanner, against the point laser, in one run.

Workload: the example's ``[points]`` (teeth 1-3, both flanks), the ``ph10``
head (all its mount rolls), the ``default`` machine and scene.

* line: :func:`gearsight.jobs.sweep_plan.sweep_plan_job` with the
  ``typical-line-scanner`` preset (target <= 10 s on this machine, issue 17);
* point: :func:`gearsight.jobs.plan.plan_job` with ``typical-plt``, the
  default exact 3D plan (the baseline of the same run).

Printed: the planning times (wall and CPU of this process: the machine is
shared, so the CPU time and the ratio to the point plan of the same run are
the figures to compare), each plan's machine time and coverage, and the
independent check of the line plan (:func:`gearsight.jobs.verify_sweeps.verify_sweeps`).

Then the issue's target as the user meets it: the whole ``gearsight plan
examples/smith-zheng-table1.toml --probe typical-line-scanner`` command, and
the same with ``--teeth all``, each run as a process (imports included), its
wall time and CPU time (user + sys, the operating system's account of the
child) against the 10 s target, and as a share of the point plan's time of
this run.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import describe

ROOT = Path(__file__).resolve().parents[1]
#: The issue's target for the whole ``plan`` command (s, wall and CPU).
TARGET_S = 10.0


def plan_command(*extra: str) -> tuple[float, float]:
    """Wall and CPU seconds (user + sys) of one ``gearsight plan`` line-scanner process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "gearsight.cli", "plan"]
        cmd += ["examples/smith-zheng-table1.toml", "--probe", "typical-line-scanner"]
        cmd += [*extra, "-o", str(Path(tmp) / "plan.json")]
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def main() -> None:
    from gearsight.geometry.points import inspection_points
    from gearsight.io.files import load_gear, load_head, load_machine, load_probe, load_sensor
    from gearsight.jobs.plan import plan_job
    from gearsight.jobs.sweep_plan import mounts_of, sweep_plan_job
    from gearsight.jobs.verify_sweeps import verify_sweeps

    gf = load_gear(ROOT / "examples" / "smith-zheng-table1.toml")
    head = load_head("ph10")
    times, machine = load_machine("default")
    sensor = load_sensor("typical-line-scanner")
    print(f"machine: {describe()}")
    t, c = time.perf_counter(), time.process_time()
    doc, plan, _ = sweep_plan_job(
        gf, sensor, "typical-line-scanner", mounts_of(head.head, head.positions), "ph10", times
    )
    t_line, c_line = time.perf_counter() - t, time.process_time() - c
    t = time.perf_counter()
    check = verify_sweeps(doc)
    t_check = time.perf_counter() - t
    pts = inspection_points(gf.gear, gf.points)
    t, c = time.perf_counter(), time.process_time()
    job = plan_job(
        gf,
        pts,
        load_probe("typical-plt"),
        head.positions,
        head.name,
        times,
        machine,
        mounts=head.head.mounts(),
    )
    t_point, c_point = time.perf_counter() - t, time.process_time() - c
    n_flanks = len(plan.sweeps and {(s.tooth, s.flank) for s in plan.sweeps}) + len(
        plan.unreachable
    )
    swept = n_flanks - len(plan.unreachable)
    print(
        f"line : planned in {t_line:6.2f} s (CPU {c_line:.2f} s): "
        f"{len(plan.sweeps)} sweeps, machine time "
        f"{plan.total_time:.2f} s (bound ratio {plan.bound_ratio:.3f}, file-order baseline "
        f"{plan.baseline_time:.2f} s), {swept}/{n_flanks} flanks covered at the density rule"
    )
    print(
        f"line : independent check {t_check:.2f} s: {check.lines} lines, {check.points} points, "
        f"{len(check.violations)} violation(s)"
    )
    c = job.chosen
    print(
        f"point: planned in {t_point:6.2f} s (CPU {c_point:.2f} s): "
        f"{c.counts['setups']} setups, machine time "
        f"{c.totals['total']:.2f} s, {len(pts) - len(c.unreachable)}/{len(pts)} points reachable"
    )
    print(f"line / point planning time: wall {t_line / t_point:.3f}, CPU {c_line / c_point:.3f}")
    for extra in ((), ("--teeth", "all")):
        wall, cpu = plan_command(*extra)
        name = " ".join(("gearsight plan", *extra))
        verdict = "met" if max(wall, cpu) <= TARGET_S else "NOT met"
        print(
            f"{name}: the whole process {wall:.2f} s wall, CPU {cpu:.2f} s (target "
            f"{TARGET_S:.0f} s: {verdict}); {cpu / c_point:.3f} of the point plan's CPU"
        )
    print(f"load average after the run: {describe().rsplit(' ', 1)[-1]}")


if __name__ == "__main__":
    main()
