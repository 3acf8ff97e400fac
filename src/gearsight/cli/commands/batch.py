"""``gearsight batch``: plan every job of a catalogue, in parallel and resumably.

The work is done by :mod:`gearsight.jobs.batch`; this module parses the options,
shows a progress bar and prints the summary.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from contextlib import nullcontext
from functools import partial

from gearsight.cli.signals import Interrupted, catch_signals, exit_code, restore
from gearsight.errors import InputError

EXIT_INCOMPLETE = 3


def register(subparsers) -> None:
    """Add the ``batch`` subcommand."""
    p = subparsers.add_parser(
        "batch",
        help="plan many gears x probes x heads from a catalogue (TOML or CSV)",
        description=(
            "Plan every job of a catalogue (docs/scaling.md) and write one folder per job "
            "(plan.json, plan.csv) and summary.csv into the output folder. Jobs already "
            "complete are skipped, so the same command resumes an interrupted batch."
        ),
    )
    p.add_argument("catalogue", help="catalogue file (.toml or .csv)")
    p.add_argument("-o", "--output", default="batch-out", help="output folder (batch-out)")
    p.add_argument(
        "--workers",
        type=int,
        help="worker processes (default: the CPUs available); with --local-cluster, Dask "
        "workers; 0 runs the jobs one after another in this process",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on a Dask distributed scheduler (needs gearsight[batch])",
    )
    where.add_argument(
        "--local-cluster",
        action="store_true",
        help="run on a Dask LocalCluster with --workers single-threaded workers",
    )
    p.add_argument("--method", choices=("optimal", "paper"), default="optimal")
    p.add_argument(
        "--visibility",
        choices=("exact", "planes"),
        default="exact",
        help="windows from exact 3D visibility and clearance in the default scene (default), "
        "or the paper's collision planes; every job's plan is verified in 3D either way",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="also plan with the other method and record it in plan.json, as gearsight plan does",
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=10.0,
        help="retract/approach distance around table and head moves (mm)",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        default=60.0,
        help="time limit of each integer programme (s); a job that hits it is not reproducible",
    )
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="exit 0 even when some plans are incomplete (unreachable points)",
    )
    p.set_defaults(func=cmd_batch)


def _check_args(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 0:
        raise InputError("--workers", f"must be 0 or more, got {args.workers}")
    if args.local_cluster and args.workers == 0:
        raise InputError("--workers", "a local cluster needs at least 1 worker")
    if not (math.isfinite(args.clearance) and args.clearance >= 0):
        raise InputError("--clearance", "must be a non-negative distance in mm")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise InputError("--time-limit", "must be a positive number of seconds")


def _progress(total: int):
    """A rich progress bar on stderr when it is a terminal, else nothing."""
    if not sys.stderr.isatty():
        return nullcontext(None)
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]batch"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[counts]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


def cmd_batch(args: argparse.Namespace) -> int:
    """Run a batch; exit 0 when every job gave a complete plan, 3 otherwise."""
    from gearsight.jobs import batch as B

    _check_args(args)
    if args.scheduler or args.local_cluster:  # before anything is written
        B.require_dask("--scheduler" if args.scheduler else "--local-cluster")
    from gearsight.sight.scene import require_3d

    require_3d()  # every job is planned or verified in 3D: one line, never a fallback
    cat = B.load_catalogue(args.catalogue)
    settings = B.Settings(
        method=args.method,
        compare=args.compare,
        clearance_mm=float(args.clearance),
        time_limit_s=float(args.time_limit),
        visibility=args.visibility,
    )
    executor = partial(B.open_executor, args.workers, args.scheduler, args.local_cluster)
    counts = dict.fromkeys(B.STATUSES, 0)

    t0 = time.perf_counter()
    old = catch_signals()  # the command's own (cli/signals.py); here too for direct calls
    try:
        with _progress(len(cat.jobs)) as bar:
            task = bar.add_task("batch", total=len(cat.jobs), counts="") if bar else None

            def on_result(res) -> None:
                counts[res.status] += 1
                if res.status in ("failed", "error"):
                    print(
                        f"gearsight: job {res.id}: {res.status}: {res.record['reason']}",
                        file=sys.stderr,
                    )
                if bar is not None:
                    shown = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
                    bar.update(task, advance=1, counts=shown)

            report = B.run_batch(cat, args.output, settings, executor, on_result)
    except (Interrupted, KeyboardInterrupt) as e:
        print(
            f"gearsight: batch interrupted; {args.output}/summary.csv lists the jobs done. "
            "Run the same command again to resume.",
            file=sys.stderr,
        )
        return exit_code(e)
    finally:
        restore(old)
    _print_report(report, time.perf_counter() - t0)
    bad = report.count("failed") + report.count("error")
    if not args.allow_partial:
        bad += report.count("incomplete")
    return EXIT_INCOMPLETE if bad else 0


def _print_report(report, wall_s: float) -> None:
    from rich.console import Console
    from rich.table import Table

    print(f"gearsight batch: {len(report.results)} jobs in {wall_s:.1f} s")
    t = Table()
    t.add_column("status")
    t.add_column("jobs", justify="right")
    for status in ("ok", "incomplete", "failed", "error"):
        t.add_row(status, str(report.count(status)))
    t.add_row("(resumed, not rerun)", str(report.resumed))
    Console(file=sys.stdout, width=100).print(t)
    print(f"summary: {report.out_dir}/summary.csv")
