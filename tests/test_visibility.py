"""Exact 3D windows: ray engine against the oracle, clearance, superset, symmetry, boundaries."""

import math

import numpy as np
import pytest

from gearsight.errors import InputError
from gearsight.geometry.points import PointSpec, inspection_points
from gearsight.io.scene_file import load_scene, parse_scene
from gearsight.sight.head import index_positions_from_angles
from gearsight.sight.scene import PartPoses, Scene, VerticalCylinder, gear_frame_pose
from gearsight.sight.visibility import exact_windows, superset_probe
from gearsight.sight.windows import TWO_PI, compute_windows

DEG = math.pi / 180


@pytest.fixture(scope="module")
def case(table1, probe):
    pts = inspection_points(table1, PointSpec(teeth=(1, 2), sections=2, points_per_profile=6))
    A, B = np.meshgrid(np.radians([15.0, 60.0, 97.5, 105.0]), np.radians(np.arange(0, 360, 60.0)))
    index = index_positions_from_angles(A.T.ravel(), B.T.ravel())
    scene = Scene(table1, probe, load_scene())
    ex = exact_windows(table1, pts, index, probe, scene)
    return pts, index, scene, ex


@pytest.fixture(scope="module")
def coarse_scene(table1, probe):
    return Scene(table1, probe, load_scene().with_check(chordal_tolerance=0.01))


def boundary_distance(iv, row, omega):
    """Angular distance of each omega to the nearest arc boundary of a row (rad)."""
    arcs = iv.row(row)
    d = np.full(omega.size, np.inf)
    for s, e in arcs:
        if e - s >= TWO_PI - 1e-12:
            continue
        for b in (s, e):
            d = np.minimum(d, np.abs((omega - b + math.pi) % TWO_PI - math.pi))
    return d


def direct_predicate(table1, probe, scene, pts, index, p, i, omega):
    """Region, rays and clearance for the real tooth and index position: no symmetry."""
    from gearsight.geometry.flank import flank_surface
    from gearsight.geometry.frames import rotate_z
    from gearsight.sight.probe import orientation_angles

    s = flank_surface(table1, pts.tooth[p], pts.flank[p], pts.z[p], pts.roll[p])
    pos = np.broadcast_to(s.position, (omega.size, 3))
    nrm = np.broadcast_to(s.normal, (omega.size, 3))
    a, o = index.a[i], index.o[i]
    alpha, phi = orientation_angles(rotate_z(nrm, omega), a, o)
    ok = probe.region.contains(alpha, phi)
    ref, a_g, o_g = gear_frame_pose(pos, a, o, omega, probe.standoff)
    beam, lens = scene.line_of_sight(pos, nrm, ref, o_g)
    clear = scene.clearance_ok(ref, a_g, o_g, approach=scene.spec.check.retract)
    return ok & beam & lens & clear


# -- the ray engine ----------------------------------------------------------------


class BruteBounds:
    """The broad phase that trimesh's ray_triangle engine asks of an rtree, by brute force.

    ``rtree`` is not a gearsight dependency; trimesh's narrow phase (plane
    intersection and barycentric test) is used unchanged.
    """

    def __init__(self, triangles):
        self.lo = triangles.min(axis=1)
        self.hi = triangles.max(axis=1)
        self.bounds = np.concatenate([self.lo.min(axis=0), self.hi.max(axis=0)])

    def intersection(self, box):
        box = np.asarray(box, float)
        d = box.size // 2
        ok = np.all((self.lo <= box[d:]) & (self.hi >= box[:d]), axis=1)
        return np.nonzero(ok)[0]


def test_embree_against_ray_triangle_oracle_on_grazing_rays(table1, coarse_scene):
    from trimesh.ray.ray_triangle import ray_triangle_id

    sc = coarse_scene
    vs, fs, nv = [], [], 0
    for v, f in sc.meshes():
        vs.append(v)
        fs.append(f + nv)
        nv += v.shape[0]
    triangles = np.vstack(vs)[np.vstack(fs)]

    lo_all, hi_all = triangles.min(axis=1), triangles.max(axis=1)

    def oracle_blocked(p0, p1):
        """Segments against trimesh's ray_triangle, one ray at a time on nearby triangles."""
        hit = np.zeros(p0.shape[0], bool)
        for j in range(p0.shape[0]):
            d = p1[j] - p0[j]
            length = float(np.linalg.norm(d))
            box_lo = np.minimum(p0[j], p1[j]) - 1e-3
            box_hi = np.maximum(p0[j], p1[j]) + 1e-3
            near = np.nonzero(np.all((lo_all <= box_hi) & (hi_all >= box_lo), axis=1))[0]
            if near.size == 0:
                continue
            tri = triangles[near]
            _, ray, loc = ray_triangle_id(
                tri, p0[j : j + 1], (d / length)[None], tree=BruteBounds(tri)
            )
            hit[j] = bool(ray.size) and bool(np.min(np.linalg.norm(loc - p0[j], axis=1)) <= length)
        return hit

    rng = np.random.default_rng(2)
    solid = sc.solid
    f_side = solid.faces[: solid.n_side_faces]
    v = solid.vertices
    # 1. transversal rays exactly through mesh vertices and edge midpoints: must hit
    k = rng.choice(f_side.shape[0], 60, replace=False)
    tri = v[f_side[k]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    q = np.concatenate([tri[:, 0], 0.5 * (tri[:, 0] + tri[:, 1]), 0.5 * (tri[:, 1] + tri[:, 2])])
    nn = np.tile(normal, (3, 1))
    tilt = rng.normal(scale=0.3, size=nn.shape)
    d = nn + tilt - np.sum(tilt * nn, axis=1, keepdims=True) * nn
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    through0, through1 = q + 2.0 * d, q - 0.05 * d
    # 2. radial rays just above / below the top face, onto a tooth's tip
    f = table1.face_width
    centre = -math.pi / table1.teeth + table1.pitch_angle * rng.integers(0, table1.teeth, 80)
    ang = centre + table1.twist_rate * f
    r_out, r_in = table1.tip_radius + 3.0, table1.tip_radius - 1.0
    unit = np.stack([np.cos(ang), np.sin(ang), np.zeros(80)], 1)
    above0, above1 = r_out * unit + [0, 0, f + 1e-3], r_in * unit + [0, 0, f + 1e-3]
    below0, below1 = r_out * unit + [0, 0, f - 1e-3], r_in * unit + [0, 0, f - 1e-3]
    # 3. rays tangent to the polygonal tip at its vertices, 1e-3 mm outside and inside
    mid = solid.n_levels // 2
    ring = v[mid * solid.n_outline : (mid + 1) * solid.n_outline]
    tip = ring[np.isclose(np.hypot(ring[:, 0], ring[:, 1]), table1.tip_radius)]
    tip = tip[rng.choice(tip.shape[0], 80, replace=False)]
    radial = tip * [1, 1, 0] / np.linalg.norm(tip * [1, 1, 0], axis=1, keepdims=True)
    tangent = np.cross([0, 0, 1.0], radial)
    out0, out1 = tip + 1e-3 * radial - 2 * tangent, tip + 1e-3 * radial + 2 * tangent
    in0, in1 = tip - 1e-3 * radial - 2 * tangent, tip - 1e-3 * radial + 2 * tangent
    cases = [
        ("through vertices and edges", through0, through1, True),
        ("just above the top face", above0, above1, False),
        ("just below the top face", below0, below1, True),
        ("tangent outside the tip", out0, out1, False),
        ("tangent inside the tip", in0, in1, True),
    ]
    for name, p0, p1, expected in cases:
        emb = sc.blocked(p0, p1)
        orc = oracle_blocked(p0, p1)
        assert np.array_equal(emb, orc), f"{name}: Embree and ray_triangle disagree"
        assert np.all(emb == expected), f"{name}: {np.sum(emb != expected)} rays wrong"


def test_analytic_oracle_agrees_with_the_mesh_away_from_boundaries(table1, probe, case):
    pts, index, scene, ex = case
    pred = ex.predicate
    rng = np.random.default_rng(4)
    b = ex.superset.base
    length = b.end - b.start
    arc = rng.choice(length.size, 1500, p=length / length.sum())
    om = (b.start[arc] + rng.uniform(0, 1, 1500) * length[arc]) % TWO_PI
    row = np.repeat(np.arange(b.n_rows), b.counts)[arc]
    pc, ic = row % ex.windows.n_point_classes, row // ex.windows.n_point_classes
    eps = 0.01 * DEG
    for ray in ("beam", "lens"):
        mesh = pred.ray_clear(ray, pc, ic, om)
        exact = pred.ray_clear(ray, pc, ic, om, analytic=True)
        bad = np.nonzero(mesh != exact)[0]
        for q in bad:  # a disagreement is a boundary within 0.01 deg
            near = [
                pred.ray_clear(ray, pc[[q]], ic[[q]], om[[q]] + f * eps, analytic=True)[0]
                for f in (-1, -0.5, 0.5, 1)
            ]
            assert mesh[q] in near


# -- clearance -----------------------------------------------------------------------


def test_clearance_bounds_and_fcl_against_analytic_distances(coarse_scene):
    sc = coarse_scene
    cyl = VerticalCylinder("c", 20.0, -5.0, 5.0)
    rng = np.random.default_rng(5)
    n = 40
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    # spheres: distance = |c - nearest| - radius
    c = rng.uniform(-60, 60, (n, 3))
    sph = PartPoses("sphere", c, eye, (4.0,))
    exact = np.linalg.norm(c - cyl.nearest(c), axis=1) - 4.0
    lo, hi = sc._gaps(sph, cyl, np.zeros((n, 3)), 30)
    assert np.all(lo <= np.maximum(exact, 0) + 1e-9) and np.all(hi >= exact - 1e-9)
    assert np.allclose(lo[exact > 0], exact[exact > 0], atol=1e-6)
    # axis-aligned boxes above the cylinder: distance = vertical gap
    c = np.column_stack([rng.uniform(-10, 10, n), rng.uniform(-10, 10, n), rng.uniform(8, 30, n)])
    box = PartPoses("box", c, eye, (3.0, 2.0, 1.0))
    exact = c[:, 2] - 1.0 - 5.0
    lo, hi = sc._gaps(box, cyl, np.zeros((n, 3)), 30)
    assert np.allclose(lo, exact, atol=1e-9) and np.all(hi >= exact - 1e-9)
    # vertical cylinders beside it: horizontal gap of the axes minus both radii
    ang = rng.uniform(0, TWO_PI, n)
    rr = rng.uniform(26, 60, n)
    c = np.column_stack([rr * np.cos(ang), rr * np.sin(ang), rng.uniform(-3, 3, n)])
    vc = PartPoses("cylinder", c, eye, (5.0, 4.0))
    exact = rr - 5.0 - 20.0
    lo, hi = sc._gaps(vc, cyl, np.zeros((n, 3)), 30)
    assert np.allclose(lo, exact, atol=1e-6) and np.allclose(hi, exact, atol=1e-6)
    # a lengthened box is the volume swept along its axis
    swept = box.lengthened(10.0)
    assert np.allclose(swept.centre[:, 2], c_box_z := box.centre[:, 2] + 5.0)
    assert swept.half == (3.0, 2.0, 6.0) and np.all(c_box_z > 0)
    # python-fcl primitives against the same analytic distances (the table is a cylinder)
    table = sc.cylinders[2]
    cz = table.z1 + rng.uniform(1, 20, n)
    c = np.column_stack([rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), cz + 1.0])
    box = PartPoses("box", c, eye, (3.0, 2.0, 1.0))
    d_fcl = np.array([sc._pair_distance(box, i, 3) for i in range(n)])
    assert np.allclose(d_fcl, cz - table.z1, atol=1e-5)
    c = np.column_stack([rng.uniform(-50, 50, (n, 2)), np.full(n, table.z1 + 30.0)])
    sph = PartPoses("sphere", c, eye, (4.0,))
    d_fcl = np.array([sc._pair_distance(sph, i, 3) for i in range(n)])
    assert np.allclose(d_fcl, 26.0, atol=1e-5)


def test_clearance_bound_never_exceeds_fcl(table1, probe, coarse_scene):
    sc = coarse_scene
    rng = np.random.default_rng(6)
    n = 60
    A = rng.uniform(0, 105 * DEG, n)
    B = rng.uniform(0, TWO_PI, n)
    idx = index_positions_from_angles(A, B)
    ang = rng.uniform(0, TWO_PI, n)
    p = np.column_stack([64 * np.cos(ang), 64 * np.sin(ang), rng.uniform(0, 22, n)])
    ref = p - probe.standoff * idx.a
    for approach in (0.0, 10.0):
        lb = sc.clearance_bound(ref, idx.a, idx.o, approach=approach)
        ex, _ = sc.clearance_exact(ref, idx.a, idx.o, approach=approach)
        assert np.all(lb <= np.maximum(ex, 0) + 1e-5)
        ok = sc.clearance_ok(ref, idx.a, idx.o, approach=approach)
        c = sc.spec.check.clearance
        assert np.array_equal(ok[np.abs(ex - c) > 0.06], (ex >= c)[np.abs(ex - c) > 0.06])


# -- the windows ---------------------------------------------------------------------


def test_collision_plane_windows_lie_in_the_superset(table1, probe, case):
    pts, index, scene, ex = case
    cp = compute_windows(table1, pts, index, probe).base
    sup = ex.superset.base
    om = np.radians(np.arange(0, 360, 0.25))
    rows = np.arange(cp.n_rows)
    assert not np.any(cp.contains(rows[:, None], om) & ~sup.contains(rows[:, None], om))
    # and the superset's probe differs from the probe only in its collision planes
    sp = superset_probe(probe)
    assert sp.region == probe.region and sp.collision.c_a[0] == 0.0


def test_exact_windows_lie_in_the_superset_and_are_valid(case):
    from assertions import assert_valid_arcs

    pts, index, scene, ex = case
    b, sup = ex.windows.base, ex.superset.base
    assert_valid_arcs(b)
    om = np.radians(np.arange(0, 360, 0.1))
    rows = np.arange(b.n_rows)
    assert not np.any(b.contains(rows[:, None], om) & ~sup.contains(rows[:, None], om))
    assert ex.stats["boundaries"] > 0 and ex.stats["unpolished_los"] == 0


def test_windows_against_the_direct_predicate_with_symmetry(table1, probe, case):
    """Both teeth, every index class, no symmetry in the reference, 1 deg grid."""
    pts, index, scene, ex = case
    om = np.radians(np.arange(0.3, 360, 1.0))
    checked = 0
    for i in range(0, len(index), 2):
        iv = ex.windows.for_index(i)
        for p in range(i % 3, len(pts), 7):
            want = direct_predicate(table1, probe, scene, pts, index, p, i, om)
            got = iv.contains(np.full(om.size, p), om)
            far = boundary_distance(iv, p, om) > 0.1 * DEG
            assert np.array_equal(got[far], want[far]), f"index {i}, point {p}"
            checked += int(far.sum())
    assert checked > 1500


def test_boundaries_sit_on_the_analytic_oracle(case):
    """Each line-of-sight boundary: the analytic verdict changes within 2e-6 rad of it."""
    pts, index, scene, ex = case
    pred, w = ex.predicate, ex.windows
    npc = w.n_point_classes
    rows = np.repeat(np.arange(w.base.n_rows), w.base.counts)
    starts, ends = w.base.start, w.base.end
    keep = (ends - starts) < TWO_PI - 1e-9
    rr = np.concatenate([rows[keep], rows[keep]])
    bb = np.concatenate([starts[keep], ends[keep]])
    pc, ic = rr % npc, rr // npc
    h = 2e-6
    changed = np.zeros(bb.size, bool)
    for ray in ("beam", "lens"):
        a = pred.ray_clear(ray, pc, ic, bb - h, analytic=True)
        b = pred.ray_clear(ray, pc, ic, bb + h, analytic=True)
        changed |= a != b
    clear_ch = pred.clearance(pc, ic, bb - h) != pred.clearance(pc, ic, bb + h)
    # python-fcl's distances of primitives scatter by about 1e-4 mm, so a clearance
    # boundary whose distance changes slowly with omega shows no change within h: its
    # least distance equals the clearance within 1e-3 mm (clearance_ok's ``certify``)
    idx = np.nonzero(~(changed | clear_ch))[0]
    _, _, ref, a_g, o_g = pred._poses(pc[idx], ic[idx], bb[idx])
    d = scene.clearance_exact(ref, a_g, o_g, approach=scene.spec.check.retract)[0]
    clear_ch[idx] = np.abs(d - scene.spec.check.clearance) < 1e-3
    sup_iv = ex.superset.base
    on_sup = np.zeros(bb.size, bool)
    for j in range(bb.size):
        arcs = sup_iv.row(int(rr[j]))
        on_sup[j] = np.any(np.abs((arcs - bb[j] + math.pi) % TWO_PI - math.pi) < 1e-9)
    # every boundary is a line-of-sight change on the oracle, a clearance change,
    # or a boundary of the closed-form superset (allowable region)
    assert np.all(changed | clear_ch | on_sup)
    assert changed.sum() >= 20 and on_sup.sum() >= 20


def test_exact_windows_feed_the_planner(table1, probe, case):
    from gearsight.planning.plan import make_plan

    pts, index, scene, ex = case
    plan = make_plan(table1, pts, index, probe, windows=ex.windows)
    assert plan.complete
    for s in plan.setups:
        ok = np.array(
            [
                ex.windows.for_index(s.index).contains(np.array([p]), np.array([w]))[0]
                for p, w in zip(s.points, s.point_omega, strict=True)
            ]
        )
        assert ok.all()


# -- the scene file ------------------------------------------------------------------


def scene_doc():
    import tomllib
    from importlib import resources

    text = resources.files("gearsight").joinpath("data/scenes/default.toml").read_text()
    return tomllib.loads(text)


def test_scene_file_round_trip_and_strictness():
    spec = load_scene("default")
    assert parse_scene({"scene": spec.to_dict()}) == spec
    doc = scene_doc()
    doc["scene"]["table"]["diametre"] = 1.0
    with pytest.raises(InputError, match="scene.table.diametre: unknown key"):
        parse_scene(doc)
    doc = scene_doc()
    doc["scene"]["probe_body"]["length"] = -3
    with pytest.raises(InputError, match="scene.probe_body.length"):
        parse_scene(doc)
    doc = scene_doc()
    del doc["scene"]["head"]
    with pytest.raises(InputError, match="scene.head"):
        parse_scene(doc)
    with pytest.raises(InputError, match="unknown top-level key"):
        parse_scene({**scene_doc(), "extra": {}})
    with pytest.raises(InputError, match="neither a file nor a scene preset"):
        load_scene("no-such-scene")


def test_arbor_must_fit_the_gear(table1, probe):
    doc = scene_doc()
    doc["scene"]["fixture"]["arbor_diameter"] = 200.0
    with pytest.raises(InputError, match="arbor_diameter"):
        Scene(table1, probe, parse_scene(doc))


# -- clamps and ram --------------------------------------------------------------------


def without(part):
    """The default scene with one part's table switched off."""
    doc = scene_doc()
    doc["scene"][part]["enabled"] = False
    return parse_scene(doc)


def with_toe_clamps(on: bool = True):
    """The default scene with its toe clamps switched on (the default) or off."""
    doc = scene_doc()
    doc["scene"]["clamps"]["toe_clamps"] = on
    return parse_scene(doc)


def test_clamps_and_ram_are_in_the_default_scene_and_can_be_switched_off(table1, probe):
    spec = load_scene("default")
    assert spec.clamps is not None and spec.clamps.enabled
    assert spec.ram is not None and spec.ram.enabled
    assert spec.clamps.toe_clamps  # their own switch, on by default (docs/exact-3d.md)
    assert spec == with_toe_clamps()
    sc = Scene(table1, probe, spec.with_check(chordal_tolerance=0.01))
    assert sc.part_names == ("gear", "arbor", "support", "table", "washer", "nut", "toe clamps")
    no_toe = Scene(table1, probe, with_toe_clamps(False))
    assert no_toe.part_names == ("gear", "arbor", "support", "table", "washer", "nut")
    assert parse_scene({"scene": with_toe_clamps(False).to_dict()}) == with_toe_clamps(False)
    assert sc.geometry.names[-1] == "ram"
    off = Scene(table1, probe, without("clamps"))
    assert off.part_names == ("gear", "arbor", "support", "table")
    assert Scene(table1, probe, without("ram")).geometry.names[-1] == "quill"
    assert parse_scene({"scene": without("ram").to_dict()}) == without("ram")
    # a scene file without the tables (older plan files) has neither part
    doc = scene_doc()
    del doc["scene"]["clamps"], doc["scene"]["ram"]
    assert parse_scene(doc).clamps is None and parse_scene(doc).ram is None
    doc = scene_doc()
    doc["scene"]["clamps"]["enabled"] = "yes"
    with pytest.raises(InputError, match="scene.clamps.enabled: must be true or false"):
        parse_scene(doc)
    doc = scene_doc()
    doc["scene"]["clamps"]["toe_clamp_height"] = 40.0
    with pytest.raises(InputError, match="scene.clamps.toe_clamp_height"):
        parse_scene(doc)
    doc = scene_doc()
    doc["scene"]["clamps"]["washer_diameter"] = 150.0
    with pytest.raises(InputError, match="scene.clamps.washer_diameter"):
        Scene(table1, probe, parse_scene(doc))


def test_a_pose_through_a_clamp_is_caught(table1, probe):
    on = Scene(table1, probe, with_toe_clamps().with_check(chordal_tolerance=0.01))
    off = Scene(table1, probe, without("clamps").with_check(chordal_tolerance=0.01))
    f = table1.face_width
    # a horizontal probe whose body lies 15 mm above the table top, over the toe clamps
    ref = np.array([[90.0, 0.0, -15.0]])
    a, o = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    assert off.clearance_ok(ref, a, o)[0]
    assert not on.clearance_ok(ref, a, o)[0]
    d, who = on.clearance_exact(ref, a, o)
    assert d[0] <= 0 and who[0] == "body / toe clamps"
    # rays across the nut and over the toe clamps
    p0 = np.array([[0.0, -50.0, f + 10.0], [120.0, 0.0, -10.0]])
    p1 = np.array([[0.0, 50.0, f + 10.0], [60.0, 0.0, -10.0]])
    names = [on.part_names[j] for j in on.blocked_by(p0, p1)]
    assert names == ["nut", "toe clamps"]
    assert np.all(on.blocked_analytic(p0, p1))
    assert np.all(off.blocked_by(p0, p1) == [1, -1])  # the arbor; nothing
    assert not np.any(off.blocked_analytic(p0[1:], p1[1:]))


def test_a_pose_that_drives_the_ram_into_the_gear_is_caught(table1, probe):
    on = Scene(table1, probe, load_scene().with_check(chordal_tolerance=0.01))
    off = Scene(table1, probe, without("ram").with_check(chordal_tolerance=0.01))
    # a probe pointing up, far under the gear: only the ram reaches down to it
    h = on.spec.head
    b = on.spec.body
    drop = b.length + b.extension_length + h.housing_height + h.quill_height + 50.0
    ref = np.array([[40.0, 0.0, table1.face_width + 40.0 - drop]])
    a, o = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    d_on, who = on.clearance_exact(ref, a, o)
    assert who[0].startswith("ram /") and d_on[0] <= 0
    assert not on.clearance_ok(ref, a, o)[0]
    assert off.clearance_ok(ref, a, o)[0]
    assert off.clearance_exact(ref, a, o)[0][0] > off.spec.check.clearance


# -- the gear mesh only where the rays need it -----------------------------------------


def test_the_sector_mesh_gives_the_full_mesh_verdicts(table1, probe):
    """Rays traced on the needed sectors only meet the gear exactly as on the whole mesh."""
    from gearsight.geometry.solid_mesh import vertex_sectors

    spec = load_scene().with_check(chordal_tolerance=0.01)
    part = Scene(table1, probe, spec)
    full = Scene(table1, probe, spec)
    full.needed_sectors = lambda p0, p1: frozenset(range(table1.teeth))
    rng = np.random.default_rng(7)
    n = 40000
    # starts in and near the tooth spaces of a few teeth, ends up to 120 mm away in any
    # direction: short rays, rays across many teeth, rays over the end faces and the axis
    r = rng.uniform(table1.root_radius - 1, table1.tip_radius + 5, n)
    th = rng.uniform(-0.4, 0.4, n) + rng.choice([0.0, 2.0, 4.0], n)
    p0 = np.column_stack(
        [r * np.cos(th), r * np.sin(th), rng.uniform(-2, table1.face_width + 2, n)]
    )
    p1 = p0 + rng.normal(size=(n, 3)) * rng.uniform(1, 60, n)[:, None]
    p1[: n // 10] = -p0[: n // 10] * rng.uniform(0.5, 1.5, (n // 10, 1))  # across the axis
    # short rays about one tooth first: a few sectors; then all: the scene grows
    short = (np.abs(th) < 0.4) & (np.linalg.norm(p1 - p0, axis=1) < 15)
    assert np.array_equal(
        part.blocked_by(p0[short], p1[short]), full.blocked_by(p0[short], p1[short])
    )
    assert part.ray_scene_builds == 1 and len(part.ray_sectors) < table1.teeth / 2
    got = part.blocked_by(p0, p1)
    want = full.blocked_by(p0, p1)
    assert part.ray_scene_builds == 2
    assert np.array_equal(got, want)
    assert 0.2 < np.mean(want == 0) < 0.9  # many rays meet the gear, many do not
    # each segment's first hit on the whole mesh lies in a sector it was said to need
    hit = np.nonzero(want == 0)[0][:2000]
    sc = full._ray_scene(p0[hit], p1[hit])
    d = p1[hit] - p0[hit]
    length = np.linalg.norm(d, axis=1)
    prim = sc.run(
        p0[hit].astype(np.float32),
        (d / length[:, None]).astype(np.float32),
        dists=length.astype(np.float32),
        query="INTERSECT",
    )
    vs = vertex_sectors(full.solid)
    for q, f in zip(hit, prim, strict=True):
        need = part.needed_sectors(p0[q : q + 1], p1[q : q + 1])
        assert set(vs[full.solid.faces[f]].tolist()) & need


def test_exact_windows_on_the_sector_mesh_agree_with_the_whole_mesh(table1, probe, case):
    pts, index, scene, ex = case
    full = whole_mesh(Scene(table1, probe, load_scene()))
    ref = exact_windows(table1, pts, index, probe, full)
    a, b = ref.windows.base, ex.windows.base
    assert len(scene.ray_sectors) < table1.teeth == len(full.ray_sectors)
    assert np.array_equal(a.offsets, b.offsets)
    assert np.max(np.abs(a.start - b.start), initial=0) <= 1e-6
    assert np.max(np.abs(a.end - b.end), initial=0) <= 1e-6


def test_vertical_gap_is_the_distance_of_vertical_cylinders(coarse_scene):
    from gearsight.sight.scene_clearance import vertical_gap

    rng = np.random.default_rng(3)
    n = 400
    centre = rng.uniform(-150, 150, (n, 3))
    part = PartPoses("cylinder", centre, np.broadcast_to(np.eye(3), (n, 3, 3)), (20.0, 60.0))
    cyl = VerticalCylinder("c", 45.0, -30.0, 0.0)
    gap = vertical_gap(part, np.zeros((n, 3)), cyl)
    # the exact distance of two coaxial-direction cylinders: disc gap and interval gap
    h = np.maximum(np.hypot(centre[:, 0], centre[:, 1]) - 65.0, 0)
    v = np.maximum(np.maximum(-30.0 - (centre[:, 2] + 60), centre[:, 2] - 60 - 0.0), 0)
    assert np.allclose(gap, np.hypot(h, v), atol=1e-12)
    # swept: a lower bound of the distance at every sub-pose of the sweep
    sweep = rng.normal(size=(n, 3)) * 30
    low = vertical_gap(part, sweep, cyl)
    for t in np.linspace(0, 1, 11):
        moved = PartPoses("cylinder", centre + t * sweep, part.axes, part.half)
        assert np.all(low <= vertical_gap(moved, np.zeros((n, 3)), cyl) + 1e-12)


@pytest.mark.parametrize(
    "teeth, module, helix, hand",
    [(90, 1.25, 0.0, "spur"), (27, 3.0, 24.0, "left")],  # narrow tooth spaces; helical
)
def test_sector_mesh_windows_of_random_gears_agree_with_the_whole_mesh(
    probe, teeth, module, helix, hand
):
    from gearsight.geometry.gear import gear_from_iso21771

    gear = gear_from_iso21771(
        teeth=teeth,
        normal_module=module,
        normal_pressure_angle=math.radians(20.0),
        helix_angle=math.radians(helix),
        hand=hand,
        profile_shift=0.1,
        face_width=18.0,
    )
    pts = inspection_points(gear, PointSpec(teeth=(1,), sections=2, points_per_profile=5))
    A, B = np.meshgrid(np.radians([30.0, 75.0, 97.5]), np.radians([0.0, 120.0, 240.0]))
    index = index_positions_from_angles(A.T.ravel(), B.T.ravel())
    spec = load_scene().with_check(chordal_tolerance=0.004)
    part = Scene(gear, probe, spec)
    full = whole_mesh(Scene(gear, probe, spec))
    # the reference refinement asks each query's own sectors
    a = exact_windows(gear, pts, index, probe, full, method="reference").windows.base
    ref = exact_windows(gear, pts, index, probe, part, method="reference")
    b = ref.windows.base
    assert len(part.ray_sectors) < teeth
    assert a.start.size > 10 and np.array_equal(a.offsets, b.offsets)
    assert np.max(np.abs(a.start - b.start)) <= 1e-6
    assert np.max(np.abs(a.end - b.end)) <= 1e-6
    # the certified refinement against the reference, in the same scene (its rays
    # reach every sector of the 27-tooth gear, whose radius is below their length)
    assert_same_windows(ref, exact_windows(gear, pts, index, probe, Scene(gear, probe, spec)))


def whole_mesh(scene):
    """The scene with every gear sector in the Embree scene (the baseline of the sectors)."""
    every = frozenset(range(scene.gear.teeth))
    scene.needed_sectors = lambda p0, p1: every
    scene.reach_sectors = lambda origins, reach: every
    return scene


def assert_same_windows(ref, new):
    """Same arcs, every end within 1e-6 rad, and less work than the reference."""
    a, b = ref.windows.base, new.windows.base
    assert a.start.size > 10 and np.array_equal(a.offsets, b.offsets)
    assert np.max(np.abs(a.start - b.start)) <= 1e-6
    assert np.max(np.abs(a.end - b.end)) <= 1e-6
    rs, ns = ref.stats, new.stats
    assert ns["samples"] == rs["samples"] and ns["boundaries"] == rs["boundaries"]
    # fewer poses checked one by one, and fewer bound evaluations than the reference's
    # full sub-grid plus its one-by-one checks
    assert ns["clearance_checked"] < rs["clearance_checked"]
    assert (
        ns["clearance_bound_samples"] + ns["clearance_checked"]
        < rs["clearance_bound_samples"] + rs["clearance_checked"]
    )
    assert 0 < ns["bisected_on_rays"] <= ns["boundaries"]
    assert ns["unpolished_los"] == rs["unpolished_los"] == 0


def test_certified_refinement_agrees_with_the_reference(table1, probe, case):
    """Table 1 (four tilts, six rotations, two teeth): the default method against the reference."""
    pts, index, scene, ex = case
    ref = exact_windows(
        table1, pts, index, probe, Scene(table1, probe, load_scene()), method="reference"
    )
    assert_same_windows(ref, ex)
    with pytest.raises(ValueError, match="unknown refinement method"):
        exact_windows(table1, pts, index, probe, scene, method="sampled")


def test_reach_sectors_hold_every_needed_sector(table1, coarse_scene):
    """Segments from the origins no longer than the reach need no sector outside the set."""
    rng = np.random.default_rng(11)
    n = 20000
    r = rng.uniform(table1.root_radius, table1.tip_radius, 40)
    th = rng.uniform(-0.2, 0.2, 40)
    origins = np.column_stack(
        [r * np.cos(th), r * np.sin(th), rng.uniform(0, table1.face_width, 40)]
    )
    for reach in (5.0, 53.0):
        held = coarse_scene.reach_sectors(origins, reach)
        assert len(held) < table1.teeth
        o = origins[rng.integers(0, 40, n)]
        d = rng.normal(size=(n, 3))
        p1 = o + d / np.linalg.norm(d, axis=1)[:, None] * reach * rng.uniform(0, 1, (n, 1)) ** 0.2
        for k in range(0, n, 500):
            assert coarse_scene.needed_sectors(o[k : k + 500], p1[k : k + 500]) <= held
    # an origin closer to the axis than the reach: every sector
    assert coarse_scene.reach_sectors(np.array([[10.0, 0.0, 5.0]]), 20.0) == frozenset(
        range(table1.teeth)
    )


def test_reserved_tooth_sectors_build_one_scene_and_give_the_whole_meshs_verdicts(table1, probe):
    """The line-scan job's reservation: tooth 1 and 5 sectors each side, wrapping round.

    Segments of 60-90 mm from tooth 1's flank that leave it within 60 deg of
    its normal and away from the axis (as :func:`sector_spread` assumes) need
    no more (one build); others still get what they need (a second build)
    and every verdict is the whole mesh's.
    """
    from gearsight.geometry.flank import flank_surface
    from gearsight.jobs.sweep_plan import sector_spread
    from gearsight.sight.stripe import flank_roll_limits

    spec = load_scene().with_check(chordal_tolerance=0.01)
    part = Scene(table1, probe, spec)
    full = Scene(table1, probe, spec)
    full.reserve_all_sectors()
    assert sector_spread(table1) == 5
    part.reserve_tooth_sectors(1, sector_spread(table1))
    assert part._reserved == frozenset([25, 26, 27, 28, 29, 0, 1, 2, 3, 4, 5])
    other = Scene(table1, probe, spec)
    other.reserve_tooth_sectors(30, 2)
    assert other._reserved == frozenset([27, 28, 29, 0, 1])
    other.reserve_tooth_sectors(1, 15)
    assert other._reserved == frozenset(range(30))
    rng = np.random.default_rng(23)
    n = 30000
    r_lo, r_hi = flank_roll_limits(table1)
    flank = rng.choice([1, -1], n)
    s = flank_surface(
        table1, 1, flank, rng.uniform(0, table1.face_width, n), rng.uniform(r_lo, r_hi, n)
    )
    # out of the surface within 60 degrees of its normal (the stripe's region allows 70)
    d = s.normal + rng.normal(size=(n, 3)) * 0.5
    d /= np.linalg.norm(d, axis=1)[:, None]
    radial = np.einsum("ij,ij->i", d[:, :2], s.position[:, :2])
    keep = (np.einsum("ij,ij->i", d, s.normal) > 0.5) & (radial > 0)
    p0 = s.position[keep] + 1e-3 * s.normal[keep]
    p1 = p0 + d[keep] * rng.uniform(60, 90, (keep.sum(), 1))
    got = part.blocked(p0, p1)
    assert part.ray_scene_builds == 1 and len(part.ray_sectors) == 11
    np.testing.assert_array_equal(got, full.blocked(p0, p1))
    assert 0.05 < got.mean() < 0.95
    # segments across the gear need more: the scene grows, the verdicts stay the whole mesh's
    q0 = p0[:2000]
    q1 = -q0 * 1.5
    np.testing.assert_array_equal(part.blocked(q0, q1), full.blocked(q0, q1))
    assert part.ray_scene_builds == 2
