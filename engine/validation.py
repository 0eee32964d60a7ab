"""Reference data and analytic solutions the validation tests and the demo compare against."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np


def koshizuka_oka_front() -> np.ndarray:
    """Dam-break surge front, Koshizuka & Oka (1996), Nucl. Sci. Eng. 123, 421-434:
    columns T = t sqrt(2 g/L) and Z = x_front/L (copied from shared/validation)."""
    text = resources.files("engine.data").joinpath("koshizuka_oka_1996_dam_break_front.csv").read_text()
    rows = [line.split(",") for line in text.splitlines() if line and not line.startswith(("#", "T"))]
    return np.array(rows, dtype=float)


def front_error(time: np.ndarray, front_x: np.ndarray, column_width: float, g: float = 9.81):
    """Simulated front x/L at the reference times, the reference, and the RMS difference."""
    reference = koshizuka_oka_front()
    T_sim = time * math.sqrt(2.0 * g / column_width)
    inside = reference[:, 0] <= T_sim[-1] + 1e-9
    ref = reference[inside]
    simulated = np.interp(ref[:, 0], T_sim, front_x / column_width)
    rms = float(np.sqrt(np.mean((simulated - ref[:, 1]) ** 2)))
    return ref[:, 0], simulated, ref[:, 1], rms


def poiseuille_velocity(z: np.ndarray, t: float, gap: float, nu: float, force: float, terms: int = 200):
    """Start-up plane Poiseuille flow between plates at z = 0 and z = gap (Morris et al. 1997, eq. 21):

    u(z, t) = F/(2 nu) z (L - z)
              - sum_n 4 F L^2/(nu pi^3 (2n+1)^3) sin((2n+1) pi z/L) exp(-(2n+1)^2 pi^2 nu t/L^2)
    """
    u = force / (2.0 * nu) * z * (gap - z)
    for n in range(terms):
        k = 2 * n + 1
        u -= (
            4.0
            * force
            * gap**2
            / (nu * math.pi**3 * k**3)
            * np.sin(k * math.pi * z / gap)
            * math.exp(-(k**2) * math.pi**2 * nu * t / gap**2)
        )
    return u


def taylor_green_energy_ratio(t: np.ndarray, nu: float, length: float) -> np.ndarray:
    """E(t)/E(0) = exp(2 b t), b = -8 pi^2 nu/L^2 for the periodic Taylor-Green vortex."""
    b = -8.0 * math.pi**2 * nu / length**2
    return np.exp(2.0 * b * t)
