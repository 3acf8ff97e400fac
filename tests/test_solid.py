"""The gear solid: analytic point-in-solid test, exact outline distance, watertight mesh."""

import math

import numpy as np
import pytest
from hypothesis import given, settings

from gearsight.geometry.flank import flank_surface
from gearsight.geometry.gear import gear_from_iso21771
from gearsight.geometry.solid import ToothOutline, clip_to_cylinder, segments_hit_gear
from gearsight.geometry.solid_mesh import EDGE_SHARE, cap_triangles, gear_mesh
from strategies import iso_gears

TOL = 0.01  # mm: coarse meshes keep the tests fast


@pytest.fixture(scope="module")
def solid(table1):
    return gear_mesh(table1, TOL)


def polyline_distance(outline, r, d):
    """Distance to a very fine polyline of the outline (three sectors), brute force."""
    g = outline.gear
    dd, rr = outline.sample(1e-7, 0.0)
    p = g.pitch_angle
    ang = np.concatenate([dd - p, dd, dd + p, [dd[0] + 2 * p]])
    rad = np.concatenate([rr, rr, rr, [rr[0]]])
    x, y = rad * np.cos(ang), rad * np.sin(ang)
    qx, qy = r * np.cos(d), r * np.sin(d)
    ax, ay, bx, by = x[:-1], y[:-1], x[1:], y[1:]
    best = np.full(qx.size, np.inf)
    for k in range(0, ax.size, 1500):
        sl = slice(k, k + 1500)
        vx, vy = bx[sl] - ax[sl], by[sl] - ay[sl]
        t = ((qx[:, None] - ax[None, sl]) * vx + (qy[:, None] - ay[None, sl]) * vy) / (
            vx * vx + vy * vy
        )
        t = np.clip(t, 0, 1)
        dist = np.hypot(qx[:, None] - ax[None, sl] - t * vx, qy[:, None] - ay[None, sl] - t * vy)
        best = np.minimum(best, dist.min(axis=1))
    return best


def test_fillet_is_tangent_and_below_the_involute(table1):
    o = ToothOutline.from_gear(table1)
    g = table1
    assert o.radial and 0 < o.fillet_radius <= 0.38 * g.normal_module + 1e-12
    assert o.fillet_top_radius <= g.base_radius + 1e-12  # the involute is untouched
    r_c, d_c = o.fillet_centre
    # tangent to the root circle and to the radial line at the flank's start angle
    assert math.isclose(r_c - o.fillet_radius, g.root_radius, abs_tol=1e-12)
    assert math.isclose(r_c * math.sin(d_c - g.beta_o), o.fillet_radius, abs_tol=1e-12)
    assert o.root_angle <= math.pi / g.teeth
    # the half width is continuous where the flank's pieces meet; just above the
    # root circle it starts at the fillet's tangent point
    eps = 1e-9
    for r in (o.fillet_top_radius, g.base_radius):
        lo, hi = o.half_width(np.array([r - eps, r + eps]))
        assert abs(lo - hi) < 1e-4
    assert abs(o.half_width(np.array([g.root_radius + 1e-12]))[0] - o.root_angle) < 1e-5


def test_root_above_the_base_circle_has_no_fillet():
    g = gear_from_iso21771(
        teeth=12,
        normal_module=3.0,
        normal_pressure_angle=math.radians(20),
        helix_angle=0.0,
        hand="spur",
        profile_shift=0.5,
        face_width=10.0,
        dedendum_factor=0.6,
    )
    assert g.root_diameter > g.base_diameter
    o = ToothOutline.from_gear(g)
    assert not o.radial and o.fillet_radius == 0 and o.start_roll > 0
    m = gear_mesh(g, 0.01).mesh
    assert m.is_watertight and m.is_volume


def test_flank_points_lie_on_the_boundary(table1):
    o = ToothOutline.from_gear(table1)
    b = np.linspace(0.01, table1.tip_roll, 30)
    z = np.linspace(0.2, table1.face_width - 0.2, 9)[:, None]
    for tooth in (1, 13, 30):
        for fl in (1, -1):
            s = flank_surface(table1, tooth, fl, z, b[None, :])
            assert np.max(np.abs(o.signed_distance_2d(s.position))) < 1e-9
            assert o.contains(s.position - 1e-6 * s.normal).all()
            assert not o.contains(s.position + 1e-6 * s.normal).any()


def test_outline_distance_is_exact(table1):
    o = ToothOutline.from_gear(table1)
    rng = np.random.default_rng(0)
    r = rng.uniform(table1.root_radius - 2, table1.tip_radius + 2, 600)
    d = rng.uniform(-math.pi / table1.teeth, math.pi / table1.teeth, 600)
    exact = o.distance_2d(r, d)
    assert np.max(np.abs(exact - polyline_distance(o, r, d))) < 1e-6


def test_fillet_ending_on_the_base_circle_has_finite_exact_distance():
    """The fillet is shortened to end on the base circle: the radial piece is one point."""
    gear = gear_from_iso21771(
        teeth=44,
        normal_module=2.973,
        normal_pressure_angle=math.radians(14.5),
        helix_angle=math.radians(28.829),
        hand="right",
        profile_shift=-0.092,
        face_width=18.3,
    )
    o = ToothOutline.from_gear(gear)
    assert o.radial and o.fillet_top_radius == gear.base_radius  # the degenerate case
    rng = np.random.default_rng(1)
    r = rng.uniform(gear.root_radius - 1, gear.tip_radius + 1, 600)
    d = rng.uniform(-math.pi / gear.teeth, math.pi / gear.teeth, 600)
    exact = o.distance_2d(r, d)
    assert np.all(np.isfinite(exact))
    assert np.max(np.abs(exact - polyline_distance(o, r, d))) < 1e-6
    dd, rr = o.sample(1e-4, 0.0)
    assert np.all(np.hypot(np.diff(dd), np.diff(rr)) > 0), "repeated outline vertex"
    s = gear_mesh(gear, 0.004)
    assert s.mesh.is_watertight and s.mesh.is_volume
    rng = np.random.default_rng(2)
    rad = np.sqrt(rng.uniform((gear.root_radius * 0.98) ** 2, (gear.tip_radius * 1.01) ** 2, 400))
    t = rng.uniform(0, 2 * math.pi, 400)
    z = rng.uniform(0.0, gear.face_width, 400)
    pts = np.stack([rad * np.cos(t), rad * np.sin(t), z], 1)
    robust = np.abs(s.outline.margin(pts)) > 2 * 0.004 * s.outline.lipschitz
    assert np.all(np.isfinite(s.outline.margin(pts)))
    assert np.array_equal(s.contains(pts)[robust], s.mesh.contains(pts)[robust])


def test_cap_triangulation_tiles_the_outline(table1):
    o = ToothOutline.from_gear(table1)
    d, r = o.sample(0.01, 0.0)
    n = table1.teeth
    theta = (-math.pi / n + table1.pitch_angle * np.arange(n)[:, None] + d[None, :]).ravel()
    rad = np.tile(r, n)
    tri = cap_triangles(theta, rad)
    xy = np.vstack([np.stack([rad * np.cos(theta), rad * np.sin(theta)], 1), [[0.0, 0.0]]])
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area = 0.5 * (
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    )
    assert np.all(area > 0), "every triangle counter-clockwise and not degenerate"
    x, y = xy[:-1, 0], xy[:-1, 1]
    shoelace = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert math.isclose(area.sum(), shoelace, rel_tol=1e-12)


def test_mesh_is_watertight_with_the_analytic_volume(table1, solid):
    m = solid.mesh
    assert m.is_watertight and m.is_winding_consistent and m.is_volume
    # volume: transverse area (analytic half width) times the face width
    o = solid.outline
    r = np.linspace(table1.root_radius, table1.tip_radius, 400001)
    w = np.nan_to_num(o.half_width(r))
    area = table1.teeth * float(np.sum(0.5 * (w[1:] * r[1:] + w[:-1] * r[:-1]) * np.diff(r))) * 2
    area += math.pi * table1.root_radius**2
    perimeter = 2 * math.pi * table1.tip_radius * 3
    assert abs(m.volume - area * table1.face_width) < TOL * perimeter * table1.face_width


def test_mesh_lies_within_the_chordal_tolerance(table1, solid):
    import trimesh

    pts, _ = trimesh.sample.sample_surface(solid.mesh, 100_000, seed=3)
    sd = solid.outline.signed_distance_2d(pts)
    cap = (np.abs(pts[:, 2]) < 1e-9) | (np.abs(pts[:, 2] - table1.face_width) < 1e-9)
    # side walls: within the tolerance of the true surface in their own section
    assert np.max(np.abs(sd[~cap])) <= TOL
    # end faces: the outline polygon lies inside the outline, off by at most the edge share
    assert np.max(sd[cap]) <= EDGE_SHARE * TOL + 1e-12
    assert np.max(np.abs(solid.outline.signed_distance_2d(solid.vertices[:-2]))) < 1e-9


def test_point_in_solid_agrees_with_the_mesh(table1, solid):
    rng = np.random.default_rng(7)
    n = 4000
    r = np.sqrt(rng.uniform((table1.root_radius - 3) ** 2, (table1.tip_radius + 2) ** 2, n))
    t = rng.uniform(0, 2 * math.pi, n)
    z = rng.uniform(-1.0, table1.face_width + 1.0, n)
    pts = np.stack([r * np.cos(t), r * np.sin(t), z], 1)
    # and points close to the flanks on both sides
    s = flank_surface(
        table1,
        rng.integers(1, 31, 1000),
        rng.choice([-1, 1], 1000),
        rng.uniform(0.5, 21.5, 1000),
        rng.uniform(0.02, table1.tip_roll - 0.01, 1000),
    )
    off = rng.choice([-1.0, 1.0], 1000)[:, None] * 3 * TOL * solid.outline.lipschitz
    pts = np.vstack([pts, s.position + off * s.normal])
    analytic = solid.contains(pts)
    mesh = solid.mesh.contains(pts)
    robust = np.abs(solid.outline.margin(pts)) > 2 * TOL * solid.outline.lipschitz
    assert robust.sum() > 4000
    assert np.array_equal(analytic[robust], mesh[robust])


@settings(max_examples=6)
@given(iso_gears())
def test_random_gears_mesh_and_point_in_solid(g):
    tol = 0.004 * g.normal_module
    s = gear_mesh(g, tol)
    m = s.mesh
    assert m.is_watertight and m.is_volume
    rng = np.random.default_rng(1)
    r = np.sqrt(rng.uniform((g.root_radius * 0.95) ** 2, (g.tip_radius * 1.02) ** 2, 400))
    t = rng.uniform(0, 2 * math.pi, 400)
    z = rng.uniform(-0.05 * g.face_width, 1.05 * g.face_width, 400)
    pts = np.stack([r * np.cos(t), r * np.sin(t), z], 1)
    robust = np.abs(s.outline.margin(pts)) > 2 * tol * s.outline.lipschitz
    assert np.array_equal(s.contains(pts)[robust], m.contains(pts)[robust])


def test_analytic_segment_test_against_dense_sampling(table1, solid):
    rng = np.random.default_rng(11)
    n = 300
    s = flank_surface(
        table1, 1, rng.choice([-1, 1], n), rng.uniform(1, 21, n), rng.uniform(0.05, 0.5, n)
    )
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where((np.sum(d * s.normal, axis=1) < 0)[:, None], -d, d)
    p0 = s.position + 2e-3 * s.normal
    p1 = p0 + 30.0 * d
    hit = segments_hit_gear(solid.outline, p0, p1)
    t = np.linspace(0, 1, 6001)
    pts = p0[:, None, :] + t[None, :, None] * (p1 - p0)[:, None, :]
    sampled = solid.contains(pts.reshape(-1, 3)).reshape(n, -1).any(axis=1)
    # dense sampling can only miss hits (chords shorter than 5 um), never invent them
    assert np.all(hit[sampled])
    assert np.sum(hit & ~sampled) <= 2
    assert 0.1 < hit.mean() < 0.9


def test_clip_to_cylinder():
    p0 = np.array([[-10.0, 0.0, 0.5], [-10.0, 5.0, 0.5], [0.0, 0.0, -1.0]])
    p1 = np.array([[10.0, 0.0, 0.5], [10.0, 5.0, 0.5], [0.0, 0.0, 3.0]])
    t0, t1, ok = clip_to_cylinder(p0, p1, 2.0, 0.0, 1.0)
    assert ok.tolist() == [True, False, True]
    assert np.allclose([t0[0], t1[0]], [0.4, 0.6])
    assert np.allclose([t0[2], t1[2]], [0.25, 0.5])


def test_sector_mesh_is_the_whole_mesh_in_pieces(table1, solid):
    from gearsight.geometry.solid_mesh import sector_mesh, vertex_sectors

    v, f = sector_mesh(solid, range(table1.teeth))
    assert np.array_equal(
        np.sort(v[f].reshape(-1, 9), axis=0),
        np.sort(solid.vertices[solid.faces].reshape(-1, 9), axis=0),
    )
    vs = vertex_sectors(solid)
    assert set(np.unique(vs).tolist()) == set(range(-1, table1.teeth))
    v3, f3 = sector_mesh(solid, [0, 1, 29])
    tri = v3[f3]
    assert 2 * f.shape[0] / table1.teeth < f3.shape[0] < 4 * f.shape[0] / table1.teeth
    # every triangle lies in, or touches, sectors 29, 0 and 1: untwisted angles in [-2p, 2p)
    p = table1.pitch_angle
    ang = np.arctan2(tri[..., 1], tri[..., 0]) - table1.twist_rate * tri[..., 2]
    ang = (ang + math.pi) % (2 * math.pi) - math.pi
    r = np.hypot(tri[..., 0], tri[..., 1])
    assert np.all((r < 1e-9) | ((ang >= -3 * p - 1e-6) & (ang <= 3 * p + 1e-6)))


def _distance_all_pieces(outline, r, d):
    """Every piece for every point and all three mirror images: the reference of the fast path."""
    half = math.pi / outline.gear.teeth
    da = np.abs(d)
    out = outline._distance_left_reference(r * np.cos(da), r * np.sin(da))
    for img in (-da, 2.0 * half - da):
        out = np.minimum(out, outline._distance_left_reference(r * np.cos(img), r * np.sin(img)))
    return out


@settings(max_examples=8, deadline=None)
@given(iso_gears())
def test_fast_outline_distance_equals_every_piece_evaluated(g):
    """The pruned distance (arcs only near their circle, images only near the mirror) is the
    full evaluation to rounding, on random gears, sharp and filleted roots, flat and 2-D input."""
    rng = np.random.default_rng(g.teeth)
    n = 4000
    r = rng.uniform(0.7 * g.root_radius, 1.2 * g.tip_radius, n)
    d = rng.uniform(-math.pi / g.teeth, math.pi / g.teeth, n)
    for factor in (0.0, 0.38, 1.0):
        o = ToothOutline.from_gear(g, factor)
        ref = _distance_all_pieces(o, r, d)
        assert np.max(np.abs(o.distance_2d(r, d) - ref)) <= 1e-12 * g.tip_radius
        grid = o.distance_2d(r.reshape(40, 100), d.reshape(40, 100))
        assert np.max(np.abs(grid.ravel() - ref)) <= 1e-12 * g.tip_radius
