"""Rigid-body kinematics on particle arrays (pure functions).

Velocity-based coupling of the seed study (eqs. 5-7): after the fluid step the
body particles' velocities v_k are projected onto a rigid motion,

    T = sum m_k v_k / M,   omega = I^-1 sum r_k x m_k v_k,   v_k <- T + omega x r_k,

with r_k = x_k - x_c and I the inertia tensor about the centre of mass (a scalar in
2D). The projection keeps the total linear and angular momentum of the particles.
In 2D the rotation is counter-clockwise in the x-z view (x right, z up), which is a
rotation about -y in right-handed x, y, z.
"""

from __future__ import annotations

import numpy as np


def centre_of_mass(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    return (m[:, None] * x).sum(axis=0) / m.sum()


def inertia(r: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Inertia about the centre: (1, 1) sum m |r|^2 in 2D; (3, 3) sum m (|r|^2 I - r r^T) in 3D."""
    r2 = np.einsum("kd,kd->k", r, r)
    if r.shape[1] == 2:
        return np.array([[float(np.sum(m * r2))]])
    return np.sum(m * r2) * np.eye(3) - np.einsum("k,ka,kb->ab", m, r, r)


def cross(omega: np.ndarray, r: np.ndarray) -> np.ndarray:
    """omega x r for every row of r (2D: omega is the scalar ccw rate)."""
    if r.shape[1] == 2:
        return omega[0] * np.stack([-r[:, 1], r[:, 0]], axis=1)
    return np.cross(omega, r)


def moment_of(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """sum r x f: (1,) ccw in 2D, (3,) in 3D."""
    if r.shape[1] == 2:
        return np.array([np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0])])
    return np.cross(r, f).sum(axis=0)


def project_rigid(r: np.ndarray, v: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, omega, rigid velocities) for particles at offsets r from their centre of mass."""
    T = (m[:, None] * v).sum(axis=0) / m.sum()
    angular = moment_of(r, m[:, None] * v)
    omega = np.linalg.solve(inertia(r, m), angular)
    return T, omega, T + cross(omega, r)


def rotation_matrix(orientation: np.ndarray, dim: int) -> np.ndarray:
    """R from an angle [theta] (2D, ccw) or a unit quaternion (w, x, y, z) (3D)."""
    if dim == 2:
        c, s = np.cos(orientation[0]), np.sin(orientation[0])
        return np.array([[c, -s], [s, c]])
    w, x, y, z = orientation
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def advance_orientation(orientation: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """theta + dt omega (2D); q <- exp(dt omega/2) q, renormalised (3D)."""
    if orientation.size == 1:
        return orientation + dt * omega
    angle = np.linalg.norm(omega) * dt
    if angle == 0.0:
        return orientation.copy()
    axis = omega / np.linalg.norm(omega)
    dq = np.concatenate([[np.cos(0.5 * angle)], np.sin(0.5 * angle) * axis])
    w1, x1, y1, z1 = dq
    w2, x2, y2, z2 = orientation
    q = np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )
    return q / np.linalg.norm(q)


def rotation_vector(orientation: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) in x, y, z: 2D (0, -theta, 0); 3D axis * angle of the quaternion."""
    if orientation.size == 1:
        return np.array([0.0, -orientation[0], 0.0])
    w = np.clip(orientation[0], -1.0, 1.0)
    angle = 2.0 * np.arccos(w)
    s = np.sqrt(max(1.0 - w * w, 0.0))
    if s < 1e-12:
        return np.zeros(3)
    axis = orientation[1:] / s
    if angle > np.pi:
        angle -= 2.0 * np.pi
    return axis * angle


def to_xyz(vector: np.ndarray, dim: int) -> np.ndarray:
    """A vector of the scene's dimension as (x, y, z); 2D (x, z) gets y = 0."""
    if dim == 3:
        return np.asarray(vector, dtype=float)
    return np.array([vector[0], 0.0, vector[1]])


def moment_to_xyz(moment: np.ndarray, dim: int) -> np.ndarray:
    """A moment as (x, y, z): 2D ccw moment M becomes (0, -M, 0)."""
    if dim == 3:
        return np.asarray(moment, dtype=float)
    return np.array([0.0, -moment[0], 0.0])
