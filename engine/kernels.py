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
    """Dimensionless shape f(q) and df/dq of Wendland C2 on q in [0, 2]."""
    s = np.clip(1.0 - 0.5 * q, 0.0, None)
    s3 = s * s * s
    f = s3 * s * (2.0 * q + 1.0)
    dfdq = -5.0 * q * s3
    return f, dfdq


def _cubic_spline_shape(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless shape f(q) and df/dq of the M4 cubic spline on q in [0, 2]."""
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    f = np.zeros_like(q)
    dfdq = np.zeros_like(q)
    qi = q[inner]
    f[inner] = 1.0 - 1.5 * qi**2 + 0.75 * qi**3
    dfdq[inner] = -3.0 * qi + 2.25 * qi**2
    qo = 2.0 - q[outer]
    f[outer] = 0.25 * qo**3
    dfdq[outer] = -0.75 * qo**2
    return f, dfdq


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
        f, dfdq = _SHAPES[self.name][0](np.asarray(r, dtype=np.float64) / self.h)
        return self._norm * f, (self._norm / self.h) * dfdq

    def w0(self) -> float:
        """Self contribution W(0)."""
        return float(self.w(np.zeros(1))[0])
