"""Measurement jobs: simulate a plan's measurement of a deviated gear, and evaluate measured points.

What ``gearsight simulate`` and ``gearsight evaluate`` do, as library calls
on file names; the main job calls them too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gearsight.metrology.alignment import AlignedSimulation
from gearsight.metrology.evaluate import Evaluation
from gearsight.metrology.options import EvaluationOptions


def simulate_plan(
    plan_path: str | Path,
    deviations_path: str | Path,
    seed: int = 0,
    probe_error: bool = True,
    helix_scans: int = 0,
) -> str:
    """Simulate the PLT measurement of a plan on a gear with known deviations.

    Parameters
    ----------
    plan_path : str or Path
        Plan JSON file (``gearsight plan -o``).
    deviations_path : str or Path
        Deviations TOML file, with an optional ``[probe_error]`` table
        (``docs/evaluation.md``).
    seed : int
        Seed of the probe noise.
    probe_error : bool
        Apply the file's probe error model; ``False`` gives an error-free probe.
    helix_scans : int
        Points of an axial helix scan added on every measured tooth flank (0:
        none), evenly over the face width at the middle of the default L_alpha:
        exact points on the deviated flank with the model's noise ``sigma0``
        along ``n_T`` (``metrology.simulate.trace_records``), after the plan's
        points in the file.

    Returns
    -------
    str
        The measured points as CSV text (``docs/evaluation.md``).
    """
    from gearsight.io.measured import simulated_csv
    from gearsight.metrology.simulate import simulate

    doc, gear, pm, dev, model = _simulation_inputs(plan_path, deviations_path, probe_error)
    records = simulate(doc, gear, dev, model, seed=seed, planned=pm).records()
    if helix_scans:
        import numpy as np

        from gearsight.metrology.deviations import default_profile_range
        from gearsight.metrology.simulate import trace_records

        rb = gear.base_radius
        active = (float(pm.roll.min()), float(pm.roll.max()))
        lo, hi = default_profile_range(gear, (rb * active[0], rb * active[1]))
        extra = trace_records(
            gear,
            dev,
            np.unique(pm.tooth),
            helix_roll=[0.5 * (lo + hi) / rb],
            helix_z=np.linspace(0.0, gear.face_width, helix_scans),
            noise=0.0 if model is None else model.sigma0,
            seed=seed,
        )
        first = int(pm.point.max()) + 1
        records += [{**r, "point": first + r["point"]} for r in extra]
    return simulated_csv(records)


def _simulation_inputs(plan_path: str | Path, deviations_path: str | Path, probe_error: bool):
    """The plan, its gear and flattened measurements, the deviations and the probe model."""
    from gearsight.io.deviations_file import parse_deviations, parse_probe_error
    from gearsight.io.plan_in import gear_from_plan, load_plan
    from gearsight.io.schema import Table, read_toml
    from gearsight.metrology.simulate import planned_measurements

    doc = load_plan(plan_path)
    gear = gear_from_plan(doc)
    pm = planned_measurements(doc)
    active = (float(pm.roll.min()), float(pm.roll.max()))
    tdoc = read_toml(deviations_path, "deviations")
    dev = parse_deviations(tdoc, gear, active, extra_tables=("probe_error",))
    model = None
    if "probe_error" in tdoc and probe_error:
        model = parse_probe_error(Table(tdoc["probe_error"], "probe_error"))
    return doc, gear, pm, dev, model


def simulate_program(
    plan_path: str | Path,
    deviations_path: str | Path,
    seed: int = 0,
    probe_error: bool = True,
    rotation_deg: float = 0.0,
    alignment_passes: int | None = None,
) -> tuple[str, str, AlignedSimulation]:
    """Play the controller running the plan's DMIS program: alignment, then every point.

    Parameters
    ----------
    plan_path, deviations_path, seed, probe_error
        As for :func:`simulate_plan`.
    rotation_deg : float
        The gear's turn on the table (deg, counter-clockwise seen from +z),
        which the program's alignment must recover.
    alignment_passes : int, optional
        Passes of the alignment block (default: the program's default,
        :data:`gearsight.metrology.alignment.ALIGNMENT_PASSES`).

    Returns
    -------
    csv : str
        The measured points as CSV (``docs/evaluation.md``); ``table_angle``
        is the planned omega, the table angle in the aligned part frame.
    dmis : str
        The DMIS results file that the program's ``OUTPUT`` statements give
        (``docs/dmis.md``, "Results"): every point in the aligned part frame.
    aligned : AlignedSimulation
    """
    import math

    from gearsight import __version__
    from gearsight.errors import InputError
    from gearsight.io.measured import simulated_csv
    from gearsight.metrology.alignment import ALIGNMENT_PASSES, aligned_simulation
    from gearsight.outputs.dmis import plan_digest, simulated_results

    if not math.isfinite(rotation_deg) or abs(rotation_deg) > 180.0:
        raise InputError(
            "--gear-rotation", f"must be a finite angle in [-180, 180] deg, got {rotation_deg!r}"
        )
    doc, gear, pm, dev, model = _simulation_inputs(plan_path, deviations_path, probe_error)
    passes = ALIGNMENT_PASSES if alignment_passes is None else alignment_passes
    al = aligned_simulation(
        doc, gear, dev, model, seed, math.radians(rotation_deg), passes, planned=pm
    )
    comments = [
        f"DMIS results simulated by gearsight {__version__} (gearsight simulate "
        "--dmis-output); see docs/dmis.md",
        f"plan digest {plan_digest(doc)}; deviations {Path(deviations_path).name}; seed {seed}; "
        f"probe error {'on' if model is not None else 'off'}",
        f"gear turned {rotation_deg:.9g} deg on the table; alignment: {passes} pass(es), "
        f"datum turn {math.degrees(al.datum_angle):.12f} deg",
    ]
    dmis = simulated_results(doc, al, comments)
    return simulated_csv(al.simulation.records()), dmis, al


def evaluate_measurement(
    gear_path: str | Path, measured_path: str | Path, options: EvaluationOptions | None = None
) -> tuple[Evaluation, dict[str, Any]]:
    """Evaluate measured points of a gear to ISO 1328-1.

    Parameters
    ----------
    gear_path : str or Path
        Gear TOML file; its ``[points]`` profile range is the default active profile.
    measured_path : str or Path
        Measured-points CSV file (``docs/evaluation.md``), DMIS results
        (``.dmo``, ``docs/dmis.md``), or a line-scan cloud CSV
        (:mod:`gearsight.io.line_cloud`; evaluated by
        :func:`gearsight.jobs.line_measurement.evaluate_line_cloud`).
    options : EvaluationOptions, optional
        Ranges, filters and outlier rules; the defaults of ``gearsight evaluate``.

    Returns
    -------
    evaluation : Evaluation
    document : dict
        The evaluation document (what ``gearsight evaluate -o`` writes).
    """
    from gearsight.geometry.points import roll_range
    from gearsight.io.dmis_results import is_dmis_results, load_dmis_results
    from gearsight.io.files import load_gear
    from gearsight.io.line_cloud import is_line_cloud
    from gearsight.io.measured import load_measured
    from gearsight.metrology.document import evaluation_document
    from gearsight.metrology.evaluate import evaluate

    if is_line_cloud(measured_path):  # a line-scan cloud: the areal path
        from gearsight.jobs.line_measurement import evaluate_line_cloud

        return evaluate_line_cloud(gear_path, measured_path, options)
    gf = load_gear(gear_path)
    opts = EvaluationOptions() if options is None else options
    roll = roll_range(gf.gear, gf.points)
    if opts.design is None and gf.modifications is not None:  # the gear file's design flank
        from dataclasses import replace

        opts = replace(opts, design=gf.modifications)
    load = load_dmis_results if is_dmis_results(measured_path) else load_measured
    ev = evaluate(gf.gear, load(measured_path), opts, roll)
    return ev, evaluation_document(ev, gf.path, str(measured_path))
