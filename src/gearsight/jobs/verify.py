"""An independent check of a plan document in the 3D scene (``gearsight verify``).

For every measurement of the plan the checker recomputes, from the gear
recorded in the plan and without any planner code (``gearsight.planning.plan``,
``gearsight.sight.windows`` and ``gearsight.sight.visibility`` are not imported):

* the geometry: the flank point and its outward normal from (tooth, flank, z,
  roll) against the recorded ``position`` and ``normal``; the probe's
  reference point ``R_z(omega) r - standoff a`` against ``probe_position``;
  ``probe_direction`` against the head's ``a``; the head's (a, o) against its
  A/B angles;
* the orientation angles (alpha, phi) against the recorded ones, and that they
  lie in the probe's allowable region;
* the line of sight of the laser ray and of the return ray (gear, fixture,
  table), :meth:`gearsight.sight.scene.Scene.line_of_sight`;
* the body clearance at the pose, along the linear CMM move to the next
  measurement of the setup (at the setup's table angle; a synchronised rotary
  scan is marched with a speed bound), and along the approach to the first
  and the retract from the last measurement of each setup;
* the coverage: every (tooth, flank, section) of the plan's scan grid is
  measured at every roll of the profile, except the points the plan lists as
  unreachable (listed as notes), and the plan's counts match what it holds.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np

from gearsight.jobs.verify_moves import (
    check_between_setups,
    check_dmis_path,
    check_rotary_dmis_path,
    dmis_distances,
)

#: Kinds of violation, in the order they are reported.
VIOLATION_KINDS = (
    "head",
    "geometry",
    "allowable region",
    "line of sight",
    "beam and aperture",
    "clearance at a pose",
    "clearance on an approach or retract",
    "clearance on a move within a setup",
    "clearance on the DMIS path",
    "clearance between setups",
    "coverage",
)
#: Tolerances of the geometry comparison: the plan file rounds to 12 decimals.
POSITION_TOL_MM = 1e-6
UNIT_TOL = 1e-8
ANGLE_TOL_RAD = 1e-8


# ---------------------------------------------------------------------------
# inputs


def scene_for_plan(
    doc: dict[str, Any],
    scene: str | None = None,
    body_clearance: float | None = None,
    retract: float | None = None,
):
    """The scene spec to check a plan in.

    Parameters
    ----------
    doc : dict
        The plan document.
    scene : str, optional
        Scene file or preset; default: the plan's recorded scene, else ``"default"``.
    body_clearance : float, optional
        Least distance of probe body and head to the scene (mm); default: the scene's.
    retract : float, optional
        Distance along the beam from a setup's first and last measuring pose
        to its ``GOTO`` point, where the moves between setups start and end
        (mm; ``gearsight verify --clearance``); default: the plan's, else 10.

    Returns
    -------
    SceneSpec
    """
    from gearsight.errors import InputError
    from gearsight.io.scene_file import load_scene, parse_scene

    vis = doc.get("visibility")
    if scene:
        spec = load_scene(scene)
    elif isinstance(vis, dict) and "scene" in vis:
        spec = parse_scene({"scene": vis["scene"]}, "plan visibility.scene")
    else:
        spec = load_scene("default")
    if retract is None and isinstance(vis, dict) and "retract_mm" in vis:
        retract = vis["retract_mm"]
    if retract is None:
        retract = 10.0  # gearsight plan's default --clearance
    for name, v in (("--body-clearance", body_clearance), ("--clearance", retract)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(name, f"must be a non-negative distance in mm, got {v!r}")
    return spec.with_check(clearance=body_clearance, retract=float(retract))


# ---------------------------------------------------------------------------
# the checks


class Verifier:
    """Collects the violations of one plan document.

    Parameters
    ----------
    doc : dict
        A validated plan document (:func:`gearsight.io.plan_in.load_plan`).
    gear : Gear
    probe : Probe
    scene : Scene
    """

    def __init__(self, doc, gear, probe, scene, thick=None, dmis=None):
        self.doc = doc
        #: (approach, retract, GOTO clearance) of the DMIS program checked (mm):
        #: :func:`gearsight.jobs.verify_moves.dmis_distances` unless given.
        self.dmis = dmis if dmis is not None else dmis_distances(doc)
        self.gear = gear
        self.probe = probe
        self.scene = scene
        #: The beam's and receiver's tubes checked beside the rays
        #: (:class:`gearsight.sight.thick_sight.ThickSight`); None: rays only.
        self.thick = thick
        self.violations: list[str] = []
        self.notes: list[str] = []
        #: One record per violation: its kind, and the setup and measurement
        #: (row of :attr:`rows`) or the setup change it concerns, where it has one.
        self.offending: list[dict[str, Any]] = []
        rows = []
        for k, s in enumerate(doc["setups"]):
            for j, m in enumerate(s["measurements"]):
                om = m["table_angle"] if s["kind"] == "rotary_scan" else s["table_angle"]
                rows.append((k, j, m, float(om)))
        self.rows = rows

    def add(
        self,
        where: str,
        reason: str,
        kind: str = "coverage",
        row: int | None = None,
        setup: int | None = None,
    ) -> None:
        """Record one violation.

        Parameters
        ----------
        where, reason : str
            Printed as ``where: reason``.
        kind : str
            One of :data:`VIOLATION_KINDS`.
        row : int, optional
            The measurement (row of :attr:`rows`) it concerns.
        setup : int, optional
            The setup it concerns; for ``"clearance between setups"`` the
            setup the move leaves.
        """
        self.violations.append(f"{where}: {reason}")
        rec: dict[str, Any] = {"kind": kind}
        if row is not None:
            k, j = self.rows[row][0], self.rows[row][1]
            rec.update(setup=int(k), measurement=int(j))
        elif setup is not None:
            rec["setup"] = int(setup)
        self.offending.append(rec)

    def kinds(self) -> dict[str, int]:
        """Number of violations of each kind, in the order of :data:`VIOLATION_KINDS`."""
        n = {k: 0 for k in VIOLATION_KINDS}
        for r in self.offending:
            n[r["kind"]] += 1
        return {k: v for k, v in n.items() if v}

    @staticmethod
    def where(k: int, j: int, m: dict) -> str:
        """Text naming one measurement."""
        return (
            f"setup {k} measurement {j} (point {m['point']}, tooth {m['tooth']} "
            f"{m['flank']} section {m['section']})"
        )

    def run(self) -> list[str]:
        """All checks; returns the violations."""
        self.check_heads()
        if self.rows:
            self.check_measurements()
            self.check_moves()
            check_dmis_path(self)
            check_rotary_dmis_path(self)
            check_between_setups(self)
        self.check_coverage()
        return self.violations

    # -- heads ------------------------------------------------------------
    def check_heads(self) -> None:
        """Unit, orthogonal (a, o), consistent with the A/B angles where given."""
        for k, s in enumerate(self.doc["setups"]):
            h = s["head"]
            a, o = np.array(h["a"], float), np.array(h["o"], float)
            if abs(np.linalg.norm(a) - 1) > UNIT_TOL or abs(np.linalg.norm(o) - 1) > UNIT_TOL:
                self.add(f"setup {k} head", "a and o must be unit vectors", "head", setup=k)
            if abs(float(a @ o)) > UNIT_TOL:
                self.add(
                    f"setup {k} head",
                    f"o is not normal to a (a . o = {a @ o:.3g})",
                    "head",
                    setup=k,
                )
            if h["A_deg"] is not None and h["B_deg"] is not None:
                A, B = math.radians(h["A_deg"]), math.radians(h["B_deg"])
                sa, ca = math.sin(A), math.cos(A)
                want = np.array([-sa * math.sin(B), sa * math.cos(B), -ca])
                if np.max(np.abs(want - a)) > UNIT_TOL:
                    self.add(
                        f"setup {k} head",
                        f"a = {np.round(a, 6).tolist()} does not follow from A = {h['A_deg']} "
                        f"deg, B = {h['B_deg']} deg (expected {np.round(want, 6).tolist()})",
                        "head",
                        setup=k,
                    )

    # -- measurements -----------------------------------------------------
    def _arrays(self):
        from gearsight.geometry.flank import FLANK_SIGNS

        rec = [r[2] for r in self.rows]
        setups = self.doc["setups"]
        tooth = np.array([m["tooth"] for m in rec])
        flank = np.array([FLANK_SIGNS[m["flank"]] for m in rec])
        z = np.array([m["z"] for m in rec], float)
        roll = np.array([m["roll"] for m in rec], float)
        omega = np.array([r[3] for r in self.rows])
        a = np.array([setups[r[0]]["head"]["a"] for r in self.rows], float)
        o = np.array([setups[r[0]]["head"]["o"] for r in self.rows], float)
        return rec, tooth, flank, z, roll, omega, a, o

    def check_measurements(self) -> None:
        """Geometry, angles, region, line of sight and clearance at every pose."""
        from gearsight.geometry.flank import flank_surface
        from gearsight.geometry.frames import rotate_z
        from gearsight.sight.probe import orientation_angles
        from gearsight.sight.scene import gear_frame_pose

        g = self.gear
        rec, tooth, flank, z, roll, omega, a, o = self._arrays()
        where = [self.where(k, j, m) for k, j, m, _ in self.rows]
        bad_input = (tooth < 1) | (tooth > g.teeth) | (z < 0) | (z > g.face_width)
        start = max(g.base_diameter, g.root_diameter)
        bad_input |= (roll < g.roll_at_diameter(start) - 1e-9) | (roll > g.tip_roll + 1e-9)
        for i in np.nonzero(bad_input)[0]:
            self.add(where[i], "tooth, z or roll lies outside the gear's flank", "geometry", i)
        good = ~bad_input
        t_safe = np.where(good, tooth, 1)
        r_safe = np.clip(roll, 0.0, g.tip_roll)
        surf = flank_surface(g, t_safe, flank, np.clip(z, 0, g.face_width), r_safe)
        pos_rec = np.array([m["position"] for m in rec], float)
        nrm_rec = np.array([m["normal"] for m in rec], float)
        d_pos = np.max(np.abs(surf.position - pos_rec), axis=1)
        d_nrm = np.max(np.abs(surf.normal - nrm_rec), axis=1)
        for i in np.nonzero(good & (d_pos > POSITION_TOL_MM))[0]:
            self.add(
                where[i],
                f"position differs from the flank point by {d_pos[i]:.3g} mm",
                "geometry",
                i,
            )
        for i in np.nonzero(good & (d_nrm > UNIT_TOL))[0]:
            self.add(
                where[i], f"normal differs from the flank normal by {d_nrm[i]:.3g}", "geometry", i
            )
        dirs = np.array([m["probe_direction"] for m in rec], float)
        for i in np.nonzero(np.max(np.abs(dirs - a), axis=1) > UNIT_TOL)[0]:
            self.add(
                where[i], "probe_direction is not the setup's approach vector a", "geometry", i
            )
        s = self.probe.standoff
        ref_m = rotate_z(surf.position, omega) - s * a
        pp = np.array([m["probe_position"] for m in rec], float)
        d_pp = np.linalg.norm(ref_m - pp, axis=1)
        for i in np.nonzero(d_pp > POSITION_TOL_MM)[0]:
            self.add(
                where[i],
                f"probe_position is {d_pp[i]:.4g} mm from R_z(omega) r - standoff a "
                f"at the table angle {omega[i]:.9f} rad",
                "geometry",
                i,
            )
        n_m = rotate_z(surf.normal, omega)
        alpha, phi = orientation_angles(n_m, a, o)
        al_rec = np.array([m["alpha"] for m in rec], float)
        ph_rec = np.array([m["phi"] for m in rec], float)
        d_al = np.abs(alpha - al_rec)
        d_ph = np.abs((phi - ph_rec + math.pi) % (2 * math.pi) - math.pi)
        for i in np.nonzero((d_al > ANGLE_TOL_RAD) | (d_ph > ANGLE_TOL_RAD))[0]:
            self.add(
                where[i],
                f"recorded (alpha, phi) = ({al_rec[i]:.6f}, {ph_rec[i]:.6f}) rad, "
                f"recomputed ({alpha[i]:.6f}, {phi[i]:.6f}) rad",
                "geometry",
                i,
            )
        in_region = self.probe.region.contains(alpha, phi)
        for i in np.nonzero(~in_region)[0]:
            self.add(
                where[i],
                f"(alpha, phi) = ({math.degrees(alpha[i]):.3f}, {math.degrees(phi[i]):.3f}) deg "
                "lies outside the allowable region",
                "allowable region",
                i,
            )
        # 3D checks in the gear frame (the environment turns with the table)
        ref_g, a_g, o_g = gear_frame_pose(surf.position, a, o, omega, s)
        self._poses = (ref_g, a_g, o_g)
        beam, lens = self.scene.line_of_sight(surf.position, surf.normal, ref_g, o_g)
        origin, emitter, lens_pt = self.scene.sight_segments(surf.position, surf.normal, ref_g, o_g)
        for label, ok, end in (("laser ray", beam, emitter), ("return ray", lens, lens_pt)):
            bad = np.nonzero(~ok)[0]
            if bad.size:
                part = self.scene.blocked_by(origin[bad], end[bad])
                for i, pt in zip(bad, part, strict=True):
                    what = self.scene.part_names[pt] if pt >= 0 else "the scene"
                    self.add(where[i], f"the {label} is blocked by the {what}", "line of sight", i)
        if self.thick is not None and self.thick.active:
            from gearsight.sight.thick_sight import thick_line_of_sight

            tb, tl = thick_line_of_sight(
                self.scene, surf.position, surf.normal, ref_g, o_g, self.thick
            )
            for label, ok, tube in (
                ("laser beam", beam & ~tb, f"cylinder of radius {self.thick.beam_radius:g} mm"),
                (
                    "receiver",
                    lens & ~tl,
                    f"cone to a lens of radius {self.thick.aperture_radius:g} mm",
                ),
            ):
                for i in np.nonzero(ok)[0]:
                    self.add(
                        where[i],
                        f"the {label}'s {tube} is not proven clear (the ray itself is)",
                        "beam and aperture",
                        i,
                    )
        clear = self.scene.clearance_ok(ref_g, a_g, o_g)
        self._report_clearance(
            np.nonzero(~clear)[0], where, ref_g, a_g, o_g, "at the pose", "clearance at a pose"
        )

    def _report_clearance(self, idx, where, ref_g, a_g, o_g, what, kind, approach=0.0) -> None:
        c = self.scene.spec.check.clearance
        if idx.size == 0:
            return
        d, who = self.scene.clearance_exact(ref_g[idx], a_g[idx], o_g[idx], approach=approach)
        for i, di, wi in zip(idx, d, who, strict=True):
            self.add(where[i], f"clearance {what}: {di:.3f} mm ({wi}) < {c:g} mm", kind, i)

    # -- moves ------------------------------------------------------------
    def check_moves(self) -> None:
        """Clearance along CMM moves within setups and on approach and retract."""
        from gearsight.geometry.frames import rotate_z

        sc = self.scene
        ref_g, a_g, o_g = self._poses
        rec = [r[2] for r in self.rows]
        where = [self.where(k, j, m) for k, j, m, _ in self.rows]
        setup_of = np.array([r[0] for r in self.rows])
        omega = np.array([r[3] for r in self.rows])
        retract = sc.spec.check.retract
        # approach to the first and retract from the last pose of each setup
        firsts = np.nonzero(np.r_[True, setup_of[1:] != setup_of[:-1]])[0]
        lasts = np.nonzero(np.r_[setup_of[1:] != setup_of[:-1], True])[0]
        if retract > 0:
            for idx, what in ((firsts, "on the approach"), (lasts, "on the retract")):
                ok = sc.clearance_ok(ref_g[idx], a_g[idx], o_g[idx], approach=retract)
                self._report_clearance(
                    idx[~ok],
                    where,
                    ref_g,
                    a_g,
                    o_g,
                    what + f" ({retract:g} mm)",
                    "clearance on an approach or retract",
                    retract,
                )
        # moves between consecutive measurements of a setup
        nxt = np.nonzero(setup_of[1:] == setup_of[:-1])[0]
        fixed = np.array(
            [self.doc["setups"][setup_of[i]]["kind"] == "fixed" for i in nxt], dtype=bool
        )
        lin = nxt[fixed] if nxt.size else nxt
        if lin.size:
            sweep = ref_g[lin + 1] - ref_g[lin]  # same table angle: a translation
            same_w = np.abs(omega[lin + 1] - omega[lin]) < 1e-12
            ok = sc.clearance_ok(ref_g[lin], a_g[lin], o_g[lin], sweep=sweep) & same_w
            for i in lin[~ok]:
                self.add(
                    where[i],
                    f"clearance on the move to measurement of point {rec[i + 1]['point']} "
                    f"is below {sc.spec.check.clearance:g} mm",
                    "clearance on a move within a setup",
                    i,
                )
        rot = nxt[~fixed] if nxt.size else nxt
        for i in rot:
            if not self._rotary_move_ok(i, omega, ref_g, a_g, o_g, rotate_z):
                self.add(
                    where[i],
                    "clearance on the synchronised move to the next point is below "
                    f"{sc.spec.check.clearance:g} mm",
                    "clearance on a move within a setup",
                    i,
                )

    def _rotary_move_ok(self, i, omega, ref_g, a_g, o_g, rotate_z) -> bool:
        """Clearance while table and CMM move together between points i and i + 1.

        The machine-frame reference point moves linearly and the table turns
        linearly between the two measurements. In the gear frame no probe
        point moves faster than ``|d ref_m| + |d omega| * rho_max`` per unit
        of the move (rho_max bounds the probe's distance from the table axis),
        so sub-poses at most ``h`` apart in that measure, each clear by
        ``c + h / 2``, bound the whole move.
        """
        sc = self.scene
        c = sc.spec.check.clearance
        w0, w1 = omega[i], omega[i + 1]
        dw = (w1 - w0 + math.pi) % (2 * math.pi) - math.pi
        r0m = rotate_z(ref_g[i], w0)
        r1m = rotate_z(ref_g[i + 1], w1)
        am = rotate_z(a_g[i], w0)
        om = rotate_z(o_g[i], w0)
        rho = float(np.max(sc.probe_radius_bound(np.stack([r0m, r1m]))))
        speed = float(np.linalg.norm(r1m - r0m)) + abs(dw) * rho
        h = 0.5
        m = max(1, math.ceil(speed / h))
        t = np.linspace(0.0, 1.0, m + 1)
        w = w0 + t * dw
        rm = r0m[None, :] + t[:, None] * (r1m - r0m)[None, :]
        ok = sc.clearance_ok(
            rotate_z(rm, -w),
            rotate_z(np.broadcast_to(am, rm.shape), -w),
            rotate_z(np.broadcast_to(om, rm.shape), -w),
            clearance=c + 0.5 * speed / m,
        )
        return bool(np.all(ok))

    # -- coverage ---------------------------------------------------------
    def check_coverage(self) -> None:
        """Every requested (tooth, flank, section) measured at every roll, or excepted."""
        doc = self.doc
        measured: dict[tuple, set] = defaultdict(set)
        listed: dict[tuple, list[int]] = defaultdict(list)
        z_of: dict[int, float] = {}
        rolls: set[float] = set()
        ids: dict[int, int] = defaultdict(int)
        for k, s in enumerate(doc["setups"]):
            scans_here = {(sc["tooth"], sc["flank"], sc["section"]) for sc in s["scans"]}
            for key in scans_here:
                listed[key].append(k)
            for j, m in enumerate(s["measurements"]):
                key = (m["tooth"], m["flank"], m["section"])
                r = round(float(m["roll"]), 9)
                measured[key].add(r)
                rolls.add(r)
                z_of.setdefault(m["section"], float(m["z"]))
                ids[int(m["point"])] += 1
                if key not in scans_here:
                    self.add(self.where(k, j, m), "measures a scan the setup does not list")
        excepted: dict[tuple, set] = defaultdict(set)
        reasons: dict[tuple, set] = defaultdict(set)
        for u in doc["unreachable"]:
            try:
                key = (u["tooth"], u["flank"], u["section"])
                r = round(float(u["roll"]), 9)
            except (KeyError, TypeError, ValueError):
                self.add("unreachable", f"entry {u!r} lacks tooth, flank, section or roll")
                continue
            excepted[key].add(r)
            reasons[key].add(str(u.get("reason", "")))
            rolls.add(r)
            if isinstance(u.get("point"), int):
                ids.setdefault(u["point"], 0)
        teeth = {k[0] for k in [*measured, *excepted, *listed]}
        flanks = {k[1] for k in [*measured, *excepted, *listed]}
        sections = {k[2] for k in [*measured, *excepted, *listed]}
        for key in sorted((t, f, s) for t in teeth for f in flanks for s in sections):
            missing = rolls - measured.get(key, set()) - excepted.get(key, set())
            label = f"scan (tooth {key[0]}, {key[1]} flank, section {key[2]})"
            if key not in listed and not measured.get(key):
                if missing:
                    self.add(label, f"is not measured ({len(missing)} point(s)) and not excepted")
            elif missing:
                self.add(
                    label,
                    f"misses {len(missing)} of its {len(rolls)} points "
                    f"(rolls {sorted(missing)[:3]}{' ...' if len(missing) > 3 else ''})",
                )
        for key in sorted(excepted):
            self.notes.append(
                f"excepted: scan (tooth {key[0]}, {key[1]} flank, section {key[2]}): "
                f"{len(excepted[key])} unreachable point(s) ({'; '.join(sorted(reasons[key]))})"
            )
        counts = doc.get("totals", {}).get("counts", {})
        n_meas = sum(len(s["measurements"]) for s in doc["setups"])
        n_scans = sum(len(s["scans"]) for s in doc["setups"])
        if "points" in counts and counts["points"] != n_meas:
            self.add("totals.counts.points", f"says {counts['points']}, the plan holds {n_meas}")
        if "scans" in counts and counts["scans"] != n_scans:
            self.add("totals.counts.scans", f"says {counts['scans']}, the plan lists {n_scans}")
        if ids:
            top = max(ids)
            gaps = sorted(set(range(top + 1)) - set(ids))
            if gaps:
                self.add(
                    "points",
                    f"{len(gaps)} point id(s) are neither measured nor unreachable "
                    f"(first {gaps[:5]})",
                )


# ---------------------------------------------------------------------------


def verify_plan(
    doc: dict[str, Any],
    probe: str | None = None,
    scene: str | None = None,
    body_clearance: float | None = None,
    retract: float | None = None,
    perturb=None,
    thick=None,
    approach_mm: float | None = None,
    retract_mm: float | None = None,
) -> tuple[list[str], Verifier]:
    """Check a loaded plan document in its 3D scene.

    Parameters
    ----------
    doc : dict
        A validated plan document (:func:`gearsight.io.plan_in.load_plan`).
    probe : str, optional
        Probe file or preset; default: the parameters recorded in the plan.
    scene, body_clearance, retract
        As for :func:`scene_for_plan`.
    perturb : gearsight.jobs.perturb.PerturbBounds, optional
        Also re-check under these set-up errors (``v.perturbation``); the
        region margin of the plan is always checked (:mod:`gearsight.jobs.perturb`).
    thick : gearsight.sight.thick_sight.ThickSight, optional
        The beam's cylinder and the receiver's cone to prove clear at every
        measurement; default: the radii the plan's ``visibility`` records,
        else the documented defaults (:mod:`gearsight.sight.thick_sight`).
    approach_mm, retract_mm : float, optional
        ``SNSET/APPRCH`` and ``SNSET/RETRCT`` of the DMIS program checked
        (``gearsight export --approach/--retract``); default 2 mm each. The
        program's ``GOTO`` clearance is ``retract`` when given, else the
        plan's ``settings.clearance_mm`` (:func:`~gearsight.jobs.verify_moves.dmis_distances`).

    Returns
    -------
    violations : list of str
        One line per violation.
    verifier : Verifier
        The checker, with its notes and the rows it checked.
    """
    from gearsight.io.files import load_probe
    from gearsight.io.plan_in import gear_from_plan, probe_from_plan
    from gearsight.jobs.perturb import check_margins, perturb_plan
    from gearsight.sight.scene import Scene, require_3d

    require_3d()
    gear = gear_from_plan(doc)
    p = load_probe(probe) if probe else probe_from_plan(doc)
    spec = scene_for_plan(doc, scene, body_clearance, retract)
    from gearsight.sight.thick_sight import thick_for_plan

    for name, d in (("--approach", approach_mm), ("--retract", retract_mm)):
        if d is not None and not (isinstance(d, (int, float)) and math.isfinite(d) and d >= 0):
            from gearsight.errors import InputError

            raise InputError(name, f"must be a non-negative distance in mm, got {d!r}")
    dmis = dmis_distances(doc, approach_mm, retract_mm, retract)
    v = Verifier(doc, gear, p, Scene(gear, p, spec), thick_for_plan(doc, thick), dmis)
    violations = v.run() + check_margins(v)
    v.perturbation = perturb_plan(v, perturb) if perturb is not None else []
    violations += [f"perturbed ({c.name}): {x}" for c in v.perturbation for x in c.violations]
    return violations, v


# ---------------------------------------------------------------------------
# the record in the plan file, and what it allows


def verification_record(
    doc: dict[str, Any],
    by: str,
    scene: str | None = None,
    body_clearance: float | None = None,
    retract: float | None = None,
) -> dict[str, Any]:
    """Verify a plan document and return its ``verification`` object (``docs/formats.md``).

    Parameters
    ----------
    doc : dict
        The plan document (as :func:`gearsight.io.plan_out.plan_document` builds
        it); it is checked as the plan file holds it, rounded and validated.
    by : str
        The command that made and verified the plan, e.g. ``"gearsight plan"``.
    scene, body_clearance, retract
        As for :func:`verify_plan`.

    Returns
    -------
    dict
        ``by``, the scene's name, clearance and retract (mm), the number of
        measurements checked, the number of violations, their count by kind
        (:data:`VIOLATION_KINDS`) and one ``offending`` record per violation
        (kind, and setup and measurement where it has them).
    """
    import json

    from gearsight.io.output import to_json
    from gearsight.io.plan_in import parse_plan

    as_written = parse_plan(json.loads(to_json(doc)))  # what the plan file holds
    return record_of(*verify_plan(as_written, None, scene, body_clearance, retract), by)


def record_of(violations: list[str], verifier: Verifier, by: str) -> dict[str, Any]:
    """The ``verification`` object of a finished check (see :func:`verification_record`)."""
    v = verifier
    spec = v.scene.spec
    return {
        "by": by,
        "scene": spec.name,
        "clearance_mm": spec.check.clearance,
        "retract_mm": spec.check.retract,
        "measurements": len(v.rows),
        "violations": len(violations),
        "kinds": v.kinds(),
        "offending": v.offending,
    }


#: The ``gearsight export`` option that exports a plan that failed verify.
ALLOW_VIOLATIONS_FLAG = "--allow-violations"


def refuse_failed(doc: dict[str, Any], allow: bool) -> None:
    """Refuse a plan whose recorded verification found violations, unless ``allow``.

    Raises
    ------
    InputError
        Naming the count and kinds of the violations and
        :data:`ALLOW_VIOLATIONS_FLAG`.
    """
    from gearsight.errors import InputError

    rec = doc.get("verification")
    if allow or not isinstance(rec, dict):
        return
    n = rec.get("violations")
    if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
        return
    kinds = rec.get("kinds") if isinstance(rec.get("kinds"), dict) else {}
    what = ", ".join(f"{c} {k}" for k, c in kinds.items())
    raise InputError(
        "verification",
        f"the plan failed verify (recorded by {rec.get('by', '?')}) with {n} violation(s)"
        + (f" ({what})" if what else "")
        + f": re-plan with --visibility exact, or pass {ALLOW_VIOLATIONS_FLAG} to export it anyway",
    )
