"""The 3D scene: fixture, rotary table, probe body and head; line of sight and clearance.

Frames (``docs/conventions.md``). The **machine frame** has z up along the
table axis; at table angle omega the gear, its arbor and support turn with the
table, ``machine_from_gear = rot_z(omega)``. The table and the fixture are
solids of revolution about the table axis and the gear turns with them, so
every query here is made in the **gear frame**, where the whole environment
is fixed: a probe pose ``(r_m, a, o)`` in the machine frame at table angle
omega is ``(R_z(-omega) r_m, R_z(-omega) a, R_z(-omega) o)`` in the gear frame
(:func:`gear_frame_pose`). The probe's reference point (laser exit) is
``R_z(omega) r - standoff a`` in the machine frame for the surface point r.

Environment (all coaxial with the table axis):

* the gear (:mod:`gearsight.geometry.solid`), z in [0, F];
* the **arbor**, a cylinder through the gear bore from the table top to
  ``arbor_above`` over the gear's top face (the gear mesh is solid to the axis:
  the arbor fills the bore, so the union is the same);
* the **support**, a spacer cylinder from the table top to the gear's
  reference face z = 0;
* the **table**, a disc under the support;
* the **clamps**, when the scene has them: a clamping washer and the arbor
  nut on the gear's top face, and the envelope of the toe clamps that hold
  the support on the table (:func:`environment_cylinders`).

Probe (:class:`ProbeGeometry`): a box body whose front face holds the laser
exit and the receiving lens, ``baseline = standoff * C_o`` along o from it
(``C_o = tan(theta)``, so the lens direction from the measured point is
``C_o o - a``); an extension cylinder along ``-a`` to the head's tilt joint
(a sphere); the head housing, the CMM quill above it and the ram above that
(when the scene has one), vertical cylinders.

Line of sight uses Embree through ``embreex`` on triangle meshes of the whole
environment; the analytic oracle (:meth:`Scene.blocked_analytic`) uses the
gear's Lipschitz margin and closed-form cylinders. Clearance uses
support-function separation bounds (vectorised) and python-fcl distances where
the bounds are not conclusive.

Modules: the scene file's content is :mod:`gearsight.sight.scene_spec`; the
shapes of the environment and of the probe parts, and the gear-frame pose, are
:mod:`gearsight.sight.scene_parts`; the clearance queries are
:mod:`gearsight.sight.scene_clearance` (a mixin of :class:`Scene`); this module
builds the scene and casts the rays. Their public names are importable from here.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gearsight.errors import InputError
from gearsight.geometry.gear import Gear
from gearsight.geometry.solid import TWO_PI, clip_to_cylinder, segments_hit_gear
from gearsight.geometry.solid_mesh import GearSolid, gear_mesh, sector_mesh
from gearsight.sight.probe import Probe
from gearsight.sight.scene_clearance import SceneClearance
from gearsight.sight.scene_parts import (
    PARTS,
    PROBE_PARTS,
    PartPoses,
    ProbeGeometry,
    VerticalCylinder,
    environment_cylinders,
    gear_frame_pose,
)
from gearsight.sight.scene_spec import (
    BodySpec,
    CheckSpec,
    FixtureSpec,
    HeadSpec,
    SceneSpec,
    TableSpec,
)

__all__ = [
    "PARTS",
    "PROBE_PARTS",
    "BodySpec",
    "CheckSpec",
    "FixtureSpec",
    "HeadSpec",
    "PartPoses",
    "ProbeGeometry",
    "Scene",
    "SceneSpec",
    "TableSpec",
    "VerticalCylinder",
    "environment_cylinders",
    "gear_frame_pose",
    "require_3d",
]

#: Visibility meshes of recent gears, shared by their scenes (a mesh is never changed).
_MESHES: dict[tuple, GearSolid] = {}
_MESH_CACHE_SIZE = 2
#: The Embree scene of the last (mesh, sectors, cylinders) and its face offsets (one: large).
_RAY_SCENES: dict[tuple, tuple] = {}
_RAY_SCENE_CACHE_SIZE = 1
#: Margin of :meth:`Scene.needed_sectors`: angular (rad), and grown tip cylinder (mm).
SECTOR_MARGIN = 1e-3


def require_3d() -> None:
    """Raise an :class:`InputError` unless the 3D libraries load.

    ``embreex`` (rays) and ``python-fcl`` (distances) are core dependencies;
    one that does not load (a broken install) ends a command with one line.
    """
    missing = []
    for mod, dist in (("embreex", "embreex"), ("fcl", "python-fcl")):
        try:
            __import__(mod)
        except ImportError:
            missing.append(dist)
    if missing:
        raise InputError(
            "--visibility",
            f"exact 3D checks need {', '.join(missing)}, which did not load: reinstall "
            "gearsight (pip install --force-reinstall gearsight)",
        )


class Scene(SceneClearance):
    """Gear, fixture, table and probe, ready for ray and clearance queries.

    Parameters
    ----------
    gear : Gear
    probe : Probe
        Standoff and C_o place the emitter and the lens.
    spec : SceneSpec
        Fixture, table, body, head and the check tolerances.

    Notes
    -----
    The visibility mesh (chordal tolerance ``spec.check.chordal_tolerance``)
    and the Embree scene are built on first use, as are the coarse gear mesh
    and the fcl objects.
    """

    def __init__(self, gear: Gear, probe: Probe, spec: SceneSpec):
        fx = spec.fixture
        if fx.arbor_diameter >= gear.root_diameter:
            raise InputError(
                "scene.fixture.arbor_diameter",
                f"{fx.arbor_diameter} must be smaller than the gear's root diameter "
                f"{gear.root_diameter}",
            )
        cl = spec.clamps
        if cl is not None and cl.enabled and cl.washer_diameter >= gear.root_diameter:
            raise InputError(
                "scene.clamps.washer_diameter",
                f"{cl.washer_diameter} must be smaller than the gear's root diameter "
                f"{gear.root_diameter} (or set scene.clamps.enabled = false)",
            )
        self.gear = gear
        self.probe = probe
        self.spec = spec
        self.geometry = ProbeGeometry.from_specs(probe, spec.body, spec.head, spec.ram)
        f = gear.face_width
        self.cylinders = environment_cylinders(spec, f)
        #: Names of the environment parts: the gear, then :attr:`cylinders`.
        self.part_names = ("gear",) + tuple(c.name for c in self.cylinders)
        self.envelope = VerticalCylinder("gear envelope", gear.tip_radius, 0.0, f)
        #: The rim below the root circle: solid material, so its distance bounds the gear's.
        self.core = VerticalCylinder("gear core", gear.root_radius, 0.0, f)
        tol = spec.check.chordal_tolerance
        #: Offset (mm) of ray origins from the surface along the normal.
        self.ray_offset = 2.0 * tol + 1e-4
        self._solid: GearSolid | None = None
        self._rays = None
        self._face_offsets: NDArray | None = None
        self._fcl = None
        #: Tooth sectors of the gear mesh in the Embree scene (:meth:`needed_sectors`).
        self.ray_sectors: frozenset[int] = frozenset()
        #: How often this scene took an Embree scene, built or from the cache (it grows with
        #: the sectors queried).
        self.ray_scene_builds = 0
        self._reserved: frozenset[int] = frozenset()

    def prepare(self) -> Scene:
        """Check the 3D libraries and build the visibility mesh and the fcl objects now.

        The Embree scene is built on the first ray query, with the tooth
        sectors that the query needs.
        """
        require_3d()
        _ = self.solid
        self._fcl_objects()
        return self

    # -- meshes and ray engine ------------------------------------------------
    @property
    def solid(self) -> GearSolid:
        """The gear solid with the visibility mesh (shared by scenes of the same gear)."""
        if self._solid is None:
            c = self.spec.check
            key = (gear_mesh, self.gear, c.chordal_tolerance, c.fillet_factor)
            if key not in _MESHES:
                while len(_MESHES) >= _MESH_CACHE_SIZE:
                    _MESHES.pop(next(iter(_MESHES)))
                _MESHES[key] = gear_mesh(self.gear, c.chordal_tolerance, c.fillet_factor)
            self._solid = _MESHES[key]
        return self._solid

    def needed_sectors(self, p0: NDArray, p1: NDArray) -> frozenset[int]:
        """Tooth sectors of the gear mesh that segments can meet.

        Parameters
        ----------
        p0, p1 : ndarray, shape (n, 3)
            Segment ends, gear frame (mm).

        Returns
        -------
        frozenset of int
            Sectors (:func:`gearsight.geometry.solid_mesh.vertex_sectors`) that
            hold the untwisted polar angles of every segment's part inside the
            tip cylinder (grown by :data:`SECTOR_MARGIN` mm), widened by
            :data:`SECTOR_MARGIN` rad on each side (a
            triangle of the mesh strays from its sectors' angles by far less:
            by the chordal tolerance over the radius). The polar angle
            along a straight line is monotone and turns by less than pi (by pi
            through the axis, where both ends' sectors are held), so the
            part's angles lie between its ends' the short way round; the
            untwisting by ``k z`` moves them by at most the ends' ``k z``.
        """
        g = self.gear
        e = SECTOR_MARGIN  # the tip cylinder grown by 1 um, for float32 hits on its boundary
        t0, t1, ok = clip_to_cylinder(p0, p1, g.tip_radius + e, -e, g.face_width + e)
        if not np.any(ok):
            return frozenset()
        v = (p1 - p0)[ok]
        a = p0[ok] + t0[ok, None] * v
        b = p0[ok] + t1[ok, None] * v
        th_a = np.arctan2(a[:, 1], a[:, 0])
        turn = (np.arctan2(b[:, 1], b[:, 0]) - th_a + math.pi) % TWO_PI - math.pi
        kz_a, kz_b = g.twist_rate * a[:, 2], g.twist_rate * b[:, 2]
        lo = th_a + np.minimum(turn, 0.0) - np.maximum(kz_a, kz_b) - SECTOR_MARGIN
        hi = th_a + np.maximum(turn, 0.0) - np.minimum(kz_a, kz_b) + SECTOR_MARGIN
        return self._sectors_of(lo, hi)

    def _sectors_of(self, lo: NDArray, hi: NDArray) -> frozenset[int]:
        """Sectors that hold some untwisted polar angle in ``[lo_i, hi_i]`` (rad)."""
        n, p = self.gear.teeth, self.gear.pitch_angle
        s_lo = np.floor(lo / p).astype(np.int64) + 1
        count = np.floor(hi / p).astype(np.int64) + 1 - s_lo + 1
        if np.max(count) >= n:
            return frozenset(range(n))
        held = np.zeros(n, dtype=bool)
        for k in range(int(np.max(count))):
            held[(s_lo[count > k] + k) % n] = True
        return frozenset(np.nonzero(held)[0].tolist())

    def reach_sectors(self, origins: NDArray, reach: float) -> frozenset[int]:
        """Tooth sectors that any segment from ``origins`` no longer than ``reach`` can meet.

        Parameters
        ----------
        origins : ndarray, shape (n, 3)
            Segment starts, gear frame (mm).
        reach : float
            Longest segment (mm).

        Returns
        -------
        frozenset of int
            A point X within ``reach`` of an origin O at radius ``r_O > reach``
            has a polar angle within ``asin(reach / r_O)`` of O's (the disc of
            radius ``reach`` about O's projection subtends that half-angle at
            the axis) and a z within ``reach`` of O's, clipped to the grown tip
            cylinder's; its untwisted angle ``theta - k z`` therefore lies in
            the interval below, widened by :data:`SECTOR_MARGIN` as in
            :meth:`needed_sectors`. Every sector when some ``r_O <= reach``.
            The set holds :meth:`needed_sectors` of every such segment.
        """
        g = self.gear
        e = SECTOR_MARGIN
        o = np.atleast_2d(np.asarray(origins, dtype=float))
        r0 = np.hypot(o[:, 0], o[:, 1])
        if o.shape[0] == 0:
            return frozenset()
        if np.min(r0) <= reach * (1.0 + 1e-9):
            return frozenset(range(g.teeth))
        dth = np.arcsin(reach / r0)
        th = np.arctan2(o[:, 1], o[:, 0])
        kz_lo = g.twist_rate * np.clip(o[:, 2] - reach, -e, g.face_width + e)
        kz_hi = g.twist_rate * np.clip(o[:, 2] + reach, -e, g.face_width + e)
        lo = th - dth - np.maximum(kz_lo, kz_hi) - e
        hi = th + dth - np.minimum(kz_lo, kz_hi) + e
        return self._sectors_of(lo, hi)

    def meshes(self) -> list[tuple[NDArray[np.float64], NDArray[np.int64]]]:
        """(vertices, faces) of the gear and the cylinders (order of :attr:`part_names`)."""
        tol = self.spec.check.chordal_tolerance
        return [(self.solid.vertices, self.solid.faces)] + [c.mesh(tol) for c in self.cylinders]

    def _ray_scene(self, p0: NDArray, p1: NDArray):
        """The Embree scene of the environment meshes, for segments p0 -> p1.

        The gear mesh enters with the sectors these segments need
        (:meth:`needed_sectors`); the scene is built again, with the union,
        when a later query needs more.
        """
        need = self.needed_sectors(p0, p1)
        if self._rays is None or not need <= self.ray_sectors:
            self._build_ray_scene(need)
        return self._rays

    def reserve_sectors(self, p0: NDArray, p1: NDArray) -> None:
        """Put the sectors that segments need into the next Embree scene (none is built).

        Saves rebuilding the scene as later queries need more sectors.
        """
        self._reserved = self._reserved | self.needed_sectors(p0, p1)

    def reserve_all_sectors(self) -> None:
        """Put every tooth sector into the next Embree scene (none is built).

        For a job whose segments reach most of the gear: one scene of the whole
        mesh costs less than the rebuilds as the sectors needed grow. The
        answers are the same (a segment meets no triangle of a sector outside
        :meth:`needed_sectors`).
        """
        self._reserved = frozenset(range(self.gear.teeth))

    def reserve_tooth_sectors(self, tooth: int, spread: int) -> None:
        """Put tooth ``tooth``'s sector and ``spread`` sectors each side of it into the next scene.

        For a job whose segments all start on one tooth (none is built): the
        scene holds these sectors from the first query on. A query that needs
        a sector outside them still gets it (:meth:`_ray_scene` builds the
        scene again with the union), so the answers do not depend on
        ``spread``; only the number of builds does.

        Parameters
        ----------
        tooth : int
            Tooth number 1..N (sector ``tooth - 1`` of
            :func:`gearsight.geometry.solid_mesh.vertex_sectors`).
        spread : int
            Sectors on either side; every sector when ``2 spread + 1 >= N``.
        """
        n = self.gear.teeth
        s = tooth - 1
        self._reserved = self._reserved | frozenset(
            (s + k) % n for k in range(-min(spread, n), min(spread, n) + 1)
        )

    def _build_ray_scene(self, need: frozenset[int]) -> None:
        """Build the Embree scene with the sectors needed, reserved and held so far.

        Embree scenes are cached (:data:`_RAY_SCENES`) by the visibility mesh,
        the sectors and the environment cylinders, so scenes of the same gear
        and environment (another probe mount, a verify after a plan) share one;
        a query never changes an Embree scene.
        """
        self.ray_sectors = self.ray_sectors | need | self._reserved
        c = self.spec.check
        key = (
            (self.gear, c.chordal_tolerance, c.fillet_factor),
            self.ray_sectors,
            tuple(self.cylinders),
        )
        if key not in _RAY_SCENES:
            while len(_RAY_SCENES) >= _RAY_SCENE_CACHE_SIZE:
                _RAY_SCENES.pop(next(iter(_RAY_SCENES)))
            _RAY_SCENES[key] = self._new_ray_scene()
        self._rays, self._face_offsets = _RAY_SCENES[key]
        self.ray_scene_builds += 1

    def _new_ray_scene(self):
        """A new Embree scene of :attr:`ray_sectors` and the cylinders, and its face offsets."""
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        tol = self.spec.check.chordal_tolerance
        gear = sector_mesh(self.solid, sorted(self.ray_sectors))
        verts, faces, off, nv = [], [], [0], 0
        for v, f in [gear] + [c.mesh(tol) for c in self.cylinders]:
            verts.append(v)
            faces.append(f + nv)
            nv += v.shape[0]
            off.append(off[-1] + f.shape[0])
        sc = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=sc,
            vertices=np.ascontiguousarray(np.concatenate(verts), dtype=np.float32),
            indices=np.ascontiguousarray(np.concatenate(faces), dtype=np.int32),
        )
        return sc, np.array(off)

    def blocked_by(self, p0: ArrayLike, p1: ArrayLike) -> NDArray[np.int64]:
        """First part each segment meets (index into :attr:`part_names`), -1 when clear.

        Parameters
        ----------
        p0, p1 : array_like, shape (n, 3)
            Segment ends in the gear frame (mm).
        """
        p0 = np.atleast_2d(np.asarray(p0, dtype=float))
        p1 = np.atleast_2d(np.asarray(p1, dtype=float))
        out = np.full(p0.shape[0], -1, dtype=np.int64)
        if p0.shape[0] == 0:
            return out
        sc = self._ray_scene(p0, p1)
        d = p1 - p0
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        prim = sc.run(
            p0.astype(np.float32),
            u.astype(np.float32),
            dists=length.astype(np.float32),
            query="INTERSECT",
        )
        hit = prim >= 0
        assert self._face_offsets is not None
        out[hit] = np.searchsorted(self._face_offsets, prim[hit], side="right") - 1
        return out

    def blocked(
        self, p0: ArrayLike, p1: ArrayLike, reach: frozenset[int] | None = None
    ) -> NDArray[np.bool_]:
        """Whether segments meet the gear, fixture or table (Embree, gear frame).

        Parameters
        ----------
        p0, p1 : array_like, shape (n, 3)
            Segment ends (mm).
        reach : frozenset of int, optional
            :meth:`reach_sectors` of origins that include every ``p0``, for a
            reach no shorter than any segment (the caller's promise). The
            Embree scene then holds these sectors and the per-segment
            :meth:`needed_sectors` is skipped.
        """
        p0 = np.atleast_2d(np.asarray(p0, dtype=float))
        p1 = np.atleast_2d(np.asarray(p1, dtype=float))
        if p0.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        if reach is None:
            sc = self._ray_scene(p0, p1)
        else:
            if self._rays is None or not reach <= self.ray_sectors:
                self._build_ray_scene(reach)
            sc = self._rays
        d = p1 - p0
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        occ = sc.run(
            p0.astype(np.float32),
            u.astype(np.float32),
            dists=length.astype(np.float32),
            query="OCCLUDED",
        )
        return occ == 0

    def blocked_analytic(self, p0: ArrayLike, p1: ArrayLike) -> NDArray[np.bool_]:
        """The analytic oracle of :meth:`blocked`: exact gear solid and cylinders.

        The gear test is :func:`gearsight.geometry.solid.segments_hit_gear` (branch and
        bound on the Lipschitz margin, resolution 1e-6 mm); a segment meets a
        cylinder exactly when its clipped parameter range is not empty.
        """
        p0 = np.atleast_2d(np.asarray(p0, dtype=float))
        p1 = np.atleast_2d(np.asarray(p1, dtype=float))
        hit = segments_hit_gear(self.solid.outline, p0, p1)
        for c in self.cylinders:
            hit |= clip_to_cylinder(p0, p1, c.radius, c.z0, c.z1)[2]
        return hit

    # -- line of sight ------------------------------------------------------
    def sight_segments(
        self, position: NDArray, normal: NDArray, ref: NDArray, o: NDArray
    ) -> tuple[NDArray, NDArray, NDArray]:
        """Ray origin (offset from the surface) and the emitter and lens positions (mm)."""
        origin = position + self.ray_offset * normal
        lens = ref + self.geometry.baseline * o
        return origin, ref, lens

    def line_of_sight(
        self,
        position: ArrayLike,
        normal: ArrayLike,
        ref: ArrayLike,
        o: ArrayLike,
        analytic: bool = False,
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Whether the laser ray and the return ray are clear (gear frame).

        Parameters
        ----------
        position, normal : array_like, shape (n, 3)
            Surface point and outward normal, gear frame.
        ref, o : array_like, shape (n, 3)
            Probe reference point (the emitter) and orientation vector, gear frame.
        analytic : bool
            Use the analytic oracle instead of Embree.

        Returns
        -------
        beam_clear, lens_clear : ndarray of bool, shape (n,)
            The segments emitter -> point and point -> lens avoid the gear
            (other than at the point: they start ``ray_offset`` off the
            surface), the fixture and the table.
        """
        origin, emitter, lens = self.sight_segments(
            *(np.atleast_2d(np.asarray(v, dtype=float)) for v in (position, normal, ref, o))
        )
        test = self.blocked_analytic if analytic else self.blocked
        return ~test(origin, emitter), ~test(origin, lens)
