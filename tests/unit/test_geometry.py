"""The wall guard's way out of a solid (engine.geometry.push_outside) and the wall normals."""

import numpy as np
import pytest

from engine import build_preset
from engine.geometry import contains, push_outside, wall_normals
from engine.scene import Box

FLOOR = Box(lo=[-0.03, -0.03], hi=[0.63, 0.0])
RIGHT_WALL = Box(lo=[0.6, 0.0], hi=[0.63, 1.0])


def test_a_point_in_a_box_leaves_by_the_nearest_face():
    moved, normal = push_outside(RIGHT_WALL, np.array([[0.605, 0.5]]), 2, 1e-4)
    np.testing.assert_allclose(moved, [[0.6 - 1e-4, 0.5]])
    np.testing.assert_allclose(normal, [[-1.0, 0.0]])


def test_a_face_that_leads_into_a_touching_solid_is_not_a_way_out():
    # Just above the floor inside the side wall: the nearest face (the wall's bottom)
    # leads into the floor; alone, the guard would put the particle there, and the
    # floor's own guard would then move it out through the tank's outer face.
    point = np.array([[0.61, 0.001]])
    alone, _ = push_outside(RIGHT_WALL, point, 2, 1e-4)
    assert contains(FLOOR, alone, 2).all()
    moved, normal = push_outside(RIGHT_WALL, point, 2, 1e-4, others=(FLOOR,))
    np.testing.assert_allclose(moved, [[0.6 - 1e-4, 0.001]])
    np.testing.assert_allclose(normal, [[-1.0, 0.0]])
    assert not contains(FLOOR, moved, 2).any() and not contains(RIGHT_WALL, moved, 2).any()


def test_when_every_face_leads_into_a_solid_the_nearest_is_taken():
    enclosed = Box(lo=[0.0, 0.0], hi=[1.0, 1.0])
    around = Box(lo=[-1.0, -1.0], hi=[2.0, 2.0])
    moved, _ = push_outside(enclosed, np.array([[0.1, 0.5]]), 2, 1e-4, others=(around,))
    np.testing.assert_allclose(moved, [[-1e-4, 0.5]])


def test_wall_normals_point_to_the_nearest_open_space_and_a_corner_takes_the_diagonal():
    """engine.geometry.wall_normals on a 0.6 m tank's floor and walls (dx = 0.01 m, three
    wall layers): on each face its normal, at the inner corners the diagonal, at a pier's
    outer corner the diagonal between its faces."""
    dx = 0.01
    pier = Box(lo=[0.2, 0.3], hi=[0.25, 0.35])
    shapes = [FLOOR, Box(lo=[-0.03, 0.0], hi=[0.0, 1.0]), RIGHT_WALL, pier]
    lo, hi = np.array([-0.03, -0.03]), np.array([0.63, 1.0])
    points = np.array(
        [
            [0.305, -0.005],  # floor
            [-0.015, 0.505],  # left wall
            [0.625, 0.505],  # right wall, third layer
            [-0.005, -0.005],  # the left inner corner
            [0.605, -0.015],  # under the right wall
            [0.205, 0.305],  # the pier's lower left outer corner
        ]
    )
    normals = wall_normals(shapes, points, lo, hi, dx, 2, reach=0.036)
    d = np.sqrt(0.5)
    np.testing.assert_allclose(
        normals, [[0, 1], [1, 0], [-1, 0], [d, d], [-1 / np.sqrt(5), 2 / np.sqrt(5)], [-d, -d]], atol=1e-12
    )


def test_grown_shapes_move_every_face_out_by_the_margin():
    import math

    from engine.geometry import grown, shape_measure
    from engine.scene import Box, Circle, Polygon

    box = grown(Box(lo=[0.0, 0.0], hi=[2.0, 1.0]), 0.1)
    assert box.lo == pytest.approx([-0.1, -0.1]) and box.hi == pytest.approx([2.1, 1.1])
    assert grown(Circle(centre=[0, 0], radius=1.0), 0.1).radius == pytest.approx(1.1)
    square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    for vertices in (square, square[::-1]):  # either turning
        out = grown(Polygon(vertices=vertices), 0.1)
        assert shape_measure(out, 2) == pytest.approx(1.2**2)
        assert min(v[0] for v in out.vertices) == pytest.approx(-0.1)
    # an L (one reflex corner): every edge 0.1 out, area = the L's grown by its perimeter
    ell = Polygon(vertices=[[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]])
    out = grown(ell, 0.1)
    assert shape_measure(out, 2) == pytest.approx(3.0 + 8 * 0.1 + 5 * 0.01 - 0.01)
    assert out.vertices[3] == pytest.approx([1.1, 1.1])  # the reflex corner, where its two edges meet
    assert math.isclose(out.vertices[0][0], -0.1) and math.isclose(out.vertices[0][1], -0.1)


@pytest.mark.parametrize(
    ("preset", "parameters"),
    [
        ("bridge_washout", {"inflow_velocity": 40.0}),  # 33 m of room for spray above the deck
        ("bridge_washout", {"dim": 3, "dx": 0.5}),
        ("floating_box", {}),
        ("dam_break", {}),
    ],
)
def test_particles_from_the_shapes_lattice_are_those_of_the_whole_domains(monkeypatch, preset, parameters):
    """build_particles lays out only the lattice points in the shapes' padded bounds
    (shape_lattice); the particles, their order and every coordinate are those it made from
    the whole domain's lattice, which it laid out before."""
    import engine.geometry

    scene = build_preset(preset, **parameters)
    from_shapes = engine.geometry.build_particles(scene)
    lo, hi = np.asarray(scene.domain.lo), np.asarray(scene.domain.hi)
    whole_domain = engine.geometry.lattice(lo, hi, scene.numerics.dx)
    monkeypatch.setattr(engine.geometry, "shape_lattice", lambda _: whole_domain)
    from_domain = engine.geometry.build_particles(scene)
    for name in ("x", "u", "kind", "group"):
        assert np.array_equal(getattr(from_shapes, name), getattr(from_domain, name)), name


def test_a_fast_bore_lays_out_its_shapes_not_its_room_for_spray():
    """At 1000 m/s the washout's domain rises 100 km above the deck (room for spray of
    v^2/g): 1.5e8 lattice points, which took minutes to lay out before `isph estimate` could
    answer; the shapes' bounds hold 2.5% of them, and the count check reads those."""
    from engine.geometry import lattice_points, shape_lattice_points

    scene = build_preset("bridge_washout", inflow_velocity=1000.0)
    domain = lattice_points(np.asarray(scene.domain.lo), np.asarray(scene.domain.hi), scene.numerics.dx)
    assert domain > 1e8
    assert shape_lattice_points(scene) < 0.05 * domain


def test_walls_with_fewer_than_eight_open_points_near_them_get_normals():
    """At dx = 0.2 m the dam break's 0.58 m tank has six open lattice points next to its
    walls: the normals' query for the 8 nearest had raised IndexError through `isph
    estimate` and `isph run` (a user review); now the nearest there are serve."""
    from engine.estimate import estimate

    cost = estimate(build_preset("dam_break", dx=0.2))
    assert cost.n_fluid == 1 and cost.n_wall == 27
    floor = Box(lo=[-0.1, -0.1], hi=[0.3, 0.0])
    points = np.array([[0.05, -0.05], [0.15, -0.05]])
    normals = wall_normals([floor], points, np.array([-0.1, -0.1]), np.array([0.3, 0.1]), 0.1, 2, 0.1)
    assert np.allclose(normals, [[0.0, 1.0], [0.0, 1.0]])
