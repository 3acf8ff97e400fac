"""The DMIS path checks of ``gearsight verify``: runs of setups and the program's segments.

The moves between setups are modelled in :mod:`gearsight.sight.setup_change`
(:func:`~gearsight.sight.setup_change.setup_change`, which the planner calls
too); :class:`~gearsight.jobs.verify.Verifier` reports what it finds. The
path within a fixed setup is :func:`gearsight.sight.dmis_path.setup_segments`.
"""

from __future__ import annotations

import numpy as np


def dmis_blocks(setups: list[dict]) -> list[list[int]]:
    """Runs of consecutive fixed setups at one head index and table angle.

    The DMIS program selects a sensor only when the head index changes and
    turns the table only when the angle changes, so a setup the planner split
    (:func:`gearsight.planning.sequence.split_setup`) runs on as one path.
    """
    blocks: list[list[int]] = []
    for k, s in enumerate(setups):
        if s["kind"] != "fixed":
            continue
        if blocks and blocks[-1][-1] == k - 1:
            p = setups[k - 1]
            if p["head"]["index"] == s["head"]["index"] and (
                abs(float(p["table_angle"]) - float(s["table_angle"])) < 1e-12
            ):
                blocks[-1].append(k)
                continue
        blocks.append([k])
    return blocks


def dmis_distances(
    doc: dict,
    approach: float | None = None,
    retract: float | None = None,
    clearance: float | None = None,
) -> tuple[float, float, float]:
    """(approach, retract, clearance) of the DMIS program (mm) that verify assumes.

    Those given (``gearsight verify --approach/--retract/--clearance``, the
    values the program was exported with), else the defaults of
    :class:`gearsight.outputs.dmis.writer.ExportOptions`
    (:data:`gearsight.sight.dmis_path.APPROACH_MM` and its neighbours), with
    the clearance the plan records (``settings.clearance_mm``) where it has one.
    """
    from gearsight.sight.dmis_path import APPROACH_MM, CLEARANCE_MM, RETRACT_MM

    if clearance is None:
        clearance = (doc.get("settings") or {}).get("clearance_mm", CLEARANCE_MM)
    return (
        float(APPROACH_MM if approach is None else approach),
        float(RETRACT_MM if retract is None else retract),
        float(clearance),
    )


def check_dmis_path(verifier) -> None:
    """Clearance along every straight CMM move the DMIS program commands in a fixed setup.

    The path is :func:`gearsight.sight.dmis_path.setup_segments` of each run
    of :func:`dmis_blocks`, with the distances of :func:`dmis_distances`, and
    straight from profile to profile within a setup whose ``profile_moves``
    is ``"direct"`` (through the ``GOTO`` points otherwise); each
    segment is swept by :meth:`gearsight.sight.scene.Scene.clearance_ok` with
    the scene's clearance, and each one that does not keep it is reported as
    ``"clearance on the DMIS path"``, naming the setup, the profile and the leg.
    """
    from gearsight.sight.dmis_path import profile_runs, setup_segments

    approach, retract, gap = verifier.dmis
    ref_g, a_g, o_g = verifier._poses
    rows = verifier.rows
    c = verifier.scene.spec.check.clearance
    first = {}
    for i, (k, _j, _, _) in enumerate(rows):
        first.setdefault(k, i)
    setups = verifier.doc["setups"]
    for block in dmis_blocks(setups):
        idx, runs, direct = [], [], []
        for k in block:
            meas = setups[k]["measurements"]
            straight = setups[k].get("profile_moves") == "direct"
            for r, run in enumerate(
                profile_runs([(m["tooth"], m["flank"], m["section"]) for m in meas])
            ):
                runs.append([len(idx) + q for q in range(len(run))])
                direct.append(straight and r > 0)  # a new setup starts at a GOTO
                idx.extend(first[k] + j for j in run)
        if not idx:
            continue
        idx = np.array(idx)
        segs = setup_segments(ref_g[idx], a_g[idx], runs, approach, retract, gap, direct)
        if not segs:
            continue
        start = np.array([s.start for s in segs])
        sweep = np.array([s.end for s in segs]) - start
        row = idx[[s.measurement for s in segs]]
        ok = verifier.scene.clearance_ok(start, a_g[row], o_g[row], sweep=sweep)
        for s, r, good in zip(segs, row, ok, strict=True):
            if good:
                continue
            k, j, m, _ = rows[r]
            verifier.add(
                verifier.where(k, j, m),
                f"clearance on the DMIS path, {s.leg} (profile tooth {m['tooth']} "
                f"{m['flank']} section {m['section']}; GOTO clearance {gap:g} mm, approach "
                f"{approach:g} mm, retract {retract:g} mm) is below {c:g} mm",
                "clearance on the DMIS path",
                int(r),
            )


def check_between_setups(verifier) -> None:
    """Clearance of the retracted moves from each setup to the next (:func:`setup_change`).

    Each change starts at the ``GOTO`` one retract distance (the scene's,
    which is the plan's ``clearance_mm``) back along the beam from the last
    measurement of the setup left, and ends at that of the first measurement
    of the next, via the safe height the entered setup records (``lift_mm``)
    where it has one; failures are reported as ``"clearance between setups"``.
    """
    import math

    from gearsight.geometry.frames import rotate_z
    from gearsight.sight.setup_change import HeadPose, setup_change

    v = verifier
    ref_g, a_g, _ = v._poses
    setups = v.doc["setups"]
    setup_of = [r[0] for r in v.rows]
    lasts = [
        i for i in range(len(v.rows)) if i + 1 == len(v.rows) or setup_of[i + 1] != setup_of[i]
    ]
    retract = v.scene.spec.check.retract
    c = v.scene.spec.check.clearance
    for i in lasts[:-1]:
        k0, k1 = setup_of[i], setup_of[i + 1]
        ends = []
        for row, k in ((i, k0), (i + 1, k1)):
            h = setups[k]["head"]
            w = v.rows[row][3]
            ab = (
                (math.radians(h["A_deg"]), math.radians(h["B_deg"]))
                if h["A_deg"] is not None and h["B_deg"] is not None
                else None
            )
            retracted = rotate_z(ref_g[row] - retract * a_g[row], w)
            ends.append(
                HeadPose(retracted, np.array(h["a"], float), np.array(h["o"], float), ab, w)
            )
        lift = float(setups[k1].get("lift_mm", 0.0) or 0.0)
        for stage, d, who in setup_change(v.scene, ends[0], ends[1], lift):
            got = f"{d:.3f} mm ({who}) < {c:g} mm" if d >= 0 else f"collision ({who})"
            v.add(
                f"setup change {k0} -> {k1}",
                f"clearance on the {stage}, retracted: {got}",
                "clearance between setups",
                setup=k0,
            )


def check_rotary_dmis_path(verifier) -> None:
    """Clearance along the stepped moves the DMIS program makes for each rotary scan.

    The moves are :func:`gearsight.sight.dmis_path.rotary_segments` with the
    distances of :func:`dmis_distances`: each straight one is swept at its
    table angle by :meth:`gearsight.sight.scene.Scene.clearance_ok`; each
    table step is sampled so that no probe point moves more than
    :data:`gearsight.sight.setup_change.MOVE_STEP_MM` between two checked
    angles, each clear by the clearance plus half that step (as
    :func:`gearsight.sight.setup_change.setup_change` checks a table
    rotation). Each move that does not keep the clearance is reported as
    ``"clearance on the DMIS path"``.
    """
    import math

    from gearsight.geometry.frames import rotate_z
    from gearsight.sight.dmis_path import rotary_segments
    from gearsight.sight.setup_change import MOVE_STEP_MM

    approach, retract, gap = verifier.dmis
    sc = verifier.scene
    c = sc.spec.check.clearance
    rows = verifier.rows
    setups = verifier.doc["setups"]
    first: dict[int, int] = {}
    for i, (k, _j, _, _) in enumerate(rows):
        first.setdefault(k, i)
    for k, s in enumerate(setups):
        if s["kind"] != "rotary_scan" or k not in first:
            continue
        idx = first[k] + np.arange(len(s["measurements"]))
        a_m, o_m = np.array(s["head"]["a"], float), np.array(s["head"]["o"], float)
        w = np.array([rows[i][3] for i in idx])
        pos = np.array([rows[i][2]["position"] for i in idx], float)
        ref_m = rotate_z(pos, w) - verifier.probe.standoff * a_m
        for seg in rotary_segments(ref_m, a_m, w, approach, retract, gap):
            if seg.omega0 == seg.omega1:
                ok = sc.clearance_ok(
                    rotate_z(seg.start, -seg.omega0)[None],
                    rotate_z(a_m, -seg.omega0)[None],
                    rotate_z(o_m, -seg.omega0)[None],
                    sweep=rotate_z(seg.end - seg.start, -seg.omega0)[None],
                )
            else:
                dw = (seg.omega1 - seg.omega0 + math.pi) % (2 * math.pi) - math.pi
                rho = float(sc.probe_radius_bound(seg.start[None])[0])
                m = max(1, math.ceil(abs(dw) * rho / MOVE_STEP_MM))
                ws = seg.omega0 + np.linspace(0.0, 1.0, m + 1) * dw
                n = ws.size
                ok = sc.clearance_ok(
                    rotate_z(np.broadcast_to(seg.start, (n, 3)), -ws),
                    rotate_z(np.broadcast_to(a_m, (n, 3)), -ws),
                    rotate_z(np.broadcast_to(o_m, (n, 3)), -ws),
                    clearance=c + 0.5 * abs(dw) * rho / m,
                )
            if np.all(ok):
                continue
            r = int(idx[seg.measurement])
            _, j, m_, _ = rows[r]
            verifier.add(
                verifier.where(k, j, m_),
                f"clearance on the DMIS path of the rotary scan, {seg.leg} (GOTO clearance "
                f"{gap:g} mm, approach {approach:g} mm, retract {retract:g} mm) is below {c:g} mm",
                "clearance on the DMIS path",
                r,
            )
