"""SPH smoothing kernels W(r, h) and their radial derivatives dW/dr.

Every kernel here has compact support 2h and is normalised so that its
integral over the plane (2D) or space (3D) is 1.

- Wendland C2 (Wendland 1995; Dehnen & Aly 2012, table 1):
  W = sigma_d (1 - q/2)^4 (2q + 1), q = r/h in [0, 2],
  sigma_2 = 7/(4 pi h^2), sigma_3 = 21/(16 pi h^3).
- Cubic B-spline M4 (Monaghan 1992):
  W = sigma_d [1 - 1.5 q^2 + 0.75 q^3] for q < 1, sigma_d 0.25 (2 - q)^3 for 1 <= q < 2,
  sigma_2 = 10/(7 pi h^2), sigma_3 = 1/(pi h^3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

SUPPORT_RADIUS_IN_H = 2.0


def _wendland_c2_shape(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless shape f(q) and (df/dq)/q of Wendland C2 on q in [0, 2]:
    f = s^4 (2q + 1), df/dq = -5 q s^3 with s = 1 - q/2, so (df/dq)/q = -5 s^3, regular at
    q = 0. Written in place: on a million pairs each temporary costs about a millisecond."""
    s = np.multiply(q, -0.5)
    s += 1.0
    np.maximum(s, 0.0, out=s)
    s3 = s * s
    s3 *= s
    f = np.multiply(q, 2.0)
    f += 1.0
    f *= s3
    f *= s
    s3 *= -5.0
    return f, s3


def _cubic_spline_shape(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless shape f(q) and (df/dq)/q of the M4 cubic spline on q in [0, 2]
    (df/dq = -3q + 2.25 q^2 inside q < 1, -0.75 (2 - q)^2 outside)."""
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    f = np.zeros_like(q)
    dfdq_over_q = np.zeros_like(q)
    qi = q[inner]
    f[inner] = 1.0 - 1.5 * qi**2 + 0.75 * qi**3
    dfdq_over_q[inner] = -3.0 + 2.25 * qi
    qo = q[outer]
    f[outer] = 0.25 * (2.0 - qo) ** 3
    dfdq_over_q[outer] = -0.75 * (2.0 - qo) ** 2 / qo
    return f, dfdq_over_q


_SHAPES: dict[str, tuple[Callable, dict[int, float]]] = {
    "wendland_c2": (_wendland_c2_shape, {2: 7.0 / (4.0 * np.pi), 3: 21.0 / (16.0 * np.pi)}),
    "cubic_spline": (_cubic_spline_shape, {2: 10.0 / (7.0 * np.pi), 3: 1.0 / np.pi}),
}

KERNEL_NAMES = tuple(_SHAPES)


@dataclass(frozen=True)
class Kernel:
    """A kernel of a given name, dimension and smoothing length h (m)."""

    name: str
    dim: int
    h: float

    def __post_init__(self) -> None:
        if self.name not in _SHAPES:
            raise ValueError(f"kernel: unknown kernel {self.name!r}; choose from {KERNEL_NAMES}")
        if self.dim not in (2, 3):
            raise ValueError(f"kernel: dimension must be 2 or 3, not {self.dim}")

    @property
    def support(self) -> float:
        """Radius beyond which W vanishes (m)."""
        return SUPPORT_RADIUS_IN_H * self.h

    @property
    def _norm(self) -> float:
        return _SHAPES[self.name][1][self.dim] / self.h**self.dim

    def w(self, r: np.ndarray) -> np.ndarray:
        """W(r) in 1/m^dim."""
        f, _ = _SHAPES[self.name][0](np.asarray(r, dtype=np.float64) / self.h)
        return self._norm * f

    def w_and_dwdr(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W(r) (1/m^dim) and dW/dr (1/m^(dim+1)), which is <= 0."""
        q = np.asarray(r, dtype=np.float64) / self.h
        f, dfdq_over_q = _SHAPES[self.name][0](q)
        return self._norm * f, (self._norm / self.h) * q * dfdq_over_q

    def w_and_dwdr_over_r(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W(r) (1/m^dim) and (dW/dr)/r (1/m^(dim+2)), <= 0 and finite at r = 0, so that
        grad_i W_ij = (dW/dr)/r (x_i - x_j) needs no division by the distance."""
        q = np.multiply(r, 1.0 / self.h)
        f, dfdq_over_q = _SHAPES[self.name][0](q)
        f *= self._norm
        dfdq_over_q *= self._norm / self.h**2
        return f, dfdq_over_q

    def w0(self) -> float:
        """Self contribution W(0)."""
        return float(self.w(np.zeros(1))[0])
