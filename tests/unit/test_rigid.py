"""Rigid projection and orientation (engine/rigid.py): exact identities, any input."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from engine.effects.bodies import bearing_gives_way
from engine.rigid import (
    advance_orientation,
    centre_of_mass,
    inertia,
    moment_of,
    project_rigid,
    rotation_matrix,
)
from engine.scene import Bearing

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


def _bodies(dim):
    return st.integers(4, 30).flatmap(
        lambda n: st.tuples(
            arrays(np.float64, (n, dim), elements=finite),
            arrays(np.float64, (n, dim), elements=finite),
            arrays(np.float64, n, elements=st.floats(0.1, 5.0)),
        )
    )


def _check_projection(x, v, m):
    spread = np.ptp(x, axis=0)
    if np.any(spread < 1e-3):  # degenerate (collinear-ish) sets have a singular inertia
        return
    c = centre_of_mass(x, m)
    r = x - c
    if np.linalg.cond(inertia(r, m)) > 1e8:
        return
    T, omega, rigid = project_rigid(r, v, m)
    scale = 1.0 + np.abs(m[:, None] * v).sum()
    np.testing.assert_allclose((m[:, None] * rigid).sum(0), (m[:, None] * v).sum(0), atol=1e-9 * scale)
    np.testing.assert_allclose(
        moment_of(r, m[:, None] * rigid),
        moment_of(r, m[:, None] * v),
        atol=1e-8 * scale * (1 + np.abs(r).max()),
    )
    # A rigid motion keeps every pair distance: (r_i - r_j).(v_i - v_j) = 0.
    dr = r[:, None, :] - r[None, :, :]
    dv = rigid[:, None, :] - rigid[None, :, :]
    rate = np.einsum("ijd,ijd->ij", dr, dv)
    assert np.abs(rate).max() <= 1e-8 * (1 + np.abs(dr).max() * np.abs(dv).max())


@settings(max_examples=60, deadline=None)
@given(_bodies(2))
def test_projection_conserves_momentum_2d(data):
    _check_projection(*data)


@settings(max_examples=60, deadline=None)
@given(_bodies(3))
def test_projection_conserves_momentum_3d(data):
    _check_projection(*data)


def test_projection_of_a_rigid_motion_is_itself():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(40, 3))
    m = rng.uniform(0.5, 2.0, 40)
    r -= centre_of_mass(r, m)
    T0, w0 = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.7])
    v = T0 + np.cross(w0, r)
    T, w, rigid = project_rigid(r, v, m)
    np.testing.assert_allclose(T, T0, atol=1e-12)
    np.testing.assert_allclose(w, w0, atol=1e-12)
    np.testing.assert_allclose(rigid, v, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, 3, elements=st.floats(-20, 20)), st.floats(1e-4, 0.1))
def test_quaternion_stays_unit_and_rotation_orthonormal(omega, dt):
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(20):
        q = advance_orientation(q, omega, dt)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12
    R = rotation_matrix(q, 3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


def test_quaternion_rotation_about_z_matches_angle():
    q = advance_orientation(np.array([1.0, 0, 0, 0]), np.array([0, 0, np.pi / 2]), 1.0)
    np.testing.assert_allclose(rotation_matrix(q, 3) @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)


def test_bearing_criterion():
    bearing = Bearing(friction=0.5, shear_capacity=100.0, uplift_capacity=50.0)
    weight = 1000.0
    # holding capacity 0.5 * (1000 - 200) + 100 = 500 N
    assert bearing_gives_way(np.array([500.0, 200.0]), weight, bearing) is None
    assert bearing_gives_way(np.array([500.1, 200.0]), weight, bearing) == "sliding"
    assert bearing_gives_way(np.array([-500.1, 200.0]), weight, bearing) == "sliding"  # either direction
    # uplift: released once F_up - W exceeds the uplift capacity, whatever the shear
    assert bearing_gives_way(np.array([0.0, 1050.0]), weight, bearing) is None
    assert bearing_gives_way(np.array([0.0, 1050.1]), weight, bearing) == "lifting"
    # 3D: horizontal magnitude
    assert bearing_gives_way(np.array([400.0, 300.1, 200.0]), weight, bearing) == "sliding"
    assert bearing_gives_way(np.array([300.0, 400.0, 200.0]), weight, bearing) is None
