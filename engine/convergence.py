"""How far a figure has converged with the particle spacing: the observed order,
Richardson's extrapolation and the grid convergence index (GCI) of three runs at
spacings h1 < h2 < h3, as the ASME procedure of Celik et al. (2008) gives them:

    Celik, Ghia, Roache, Freitas, Coleman & Raad (2008), "Procedure for estimation and
    reporting of uncertainty due to discretization in CFD applications",
    J. Fluids Eng. 130, 078001 (their equations 1-10; Roache 1994 for the GCI).

With r21 = h2/h1, r32 = h3/h2, e21 = f2 - f1, e32 = f3 - f2 and s = sign(e32/e21), the
order p solves p = |ln|e32/e21| + q(p)| / ln r21, q(p) = ln((r21^p - s)/(r32^p - s))
(fixed-point iteration; q = 0 for a constant ratio); then
f_ext = (r21^p f1 - f2)/(r21^p - 1), and GCI_fine = 1.25 |e21/f1| / (r21^p - 1), a band
about f1 that holds the spacing-converged value with about 95% confidence when the runs
are in the asymptotic range: an order near the method's (about 1-2 for SPH) says they
are. Oscillating figures (s < 0) and orders far off give no GCI: the spread of the
three is then the honest uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SAFETY_FACTOR = 1.25  # Celik et al. (2008) for three grids
# Orders outside this range say the three runs are not in the asymptotic range (SPH's
# formal order is 1-2; an order of 6 from three coarse runs is chance, not convergence).
PLAUSIBLE_ORDER = (0.5, 4.0)


@dataclass(frozen=True)
class GridConvergence:
    """A figure over three spacings (fine first): how it converges and what it tells."""

    spacings: tuple[float, float, float]  # h1 < h2 < h3, m
    values: tuple[float, float, float]  # f1, f2, f3 at them
    behaviour: str  # "monotone", "oscillating", "diverging" (the change grows as dx falls), "unchanged"
    order: float | None  # observed p
    extrapolated: float | None  # Richardson's f_ext
    gci_fine: float | None  # relative band about f1 (0.05: +-5%)
    spread: float  # (max - min) / |f1| of the three

    @property
    def in_asymptotic_range(self) -> bool:
        lo, hi = PLAUSIBLE_ORDER
        return self.behaviour == "monotone" and self.order is not None and lo <= self.order <= hi

    def describe(self, name: str, scale: float = 1.0, unit: str = "") -> str:
        """One line for a person; values divided by `scale` and given in `unit`."""
        h = ", ".join(f"{v / scale:.4g}" for v in self.values)
        spacings = ", ".join(f"{s:g}" for s in self.spacings)
        line = f"{name}: {h} {unit} at dx = {spacings} m".replace("  ", " ")
        if self.behaviour == "unchanged":
            return f"{line}: the same at the two finest spacings"
        spread = f"the three spread over {self.spread:.0%} of the finest"
        if self.behaviour == "oscillating":
            return f"{line}: oscillates with dx (no order, no GCI); {spread}"
        if self.behaviour == "diverging":
            return f"{line}: changes more at each refinement (not converging yet, no GCI); {spread}"
        order = f"observed order {self.order:.2f}"
        if not self.in_asymptotic_range:
            lo, hi = PLAUSIBLE_ORDER
            return (
                f"{line}: {order}, outside {lo:g}-{hi:g}: not yet in the asymptotic range, no GCI; {spread}"
            )
        band = abs(self.gci_fine * self.values[0]) / scale
        return (
            f"{line}: {order}, extrapolated {self.extrapolated / scale:.4g} {unit}, "
            f"GCI {self.gci_fine:.1%} (the finest run's value +-{band:.3g} {unit})"
        ).replace("  ", " ")


def grid_convergence(spacings, values, max_iterations: int = 100) -> GridConvergence:
    """The convergence of `values` over three `spacings` (any order; m), see the module doc.
    ValueError for fewer or more than three, equal spacings or a non-finite value."""
    if len(spacings) != 3 or len(values) != 3:
        raise ValueError(f"three spacings and three values are needed, not {len(spacings)} and {len(values)}")
    pairs = sorted(zip((float(h) for h in spacings), (float(f) for f in values)))
    (h1, f1), (h2, f2), (h3, f3) = pairs
    if not (0.0 < h1 < h2 < h3):
        raise ValueError(f"spacings must be positive and distinct, not {[h1, h2, h3]}")
    if not all(math.isfinite(f) for f in (f1, f2, f3)):
        raise ValueError(f"values must be finite, not {[f1, f2, f3]}")
    top = max(abs(f1), abs(f2), abs(f3))
    spread = (max(f1, f2, f3) - min(f1, f2, f3)) / abs(f1) if f1 != 0.0 else math.inf
    e21, e32 = f2 - f1, f3 - f2
    tiny = 1e-12 * top
    if abs(e21) <= tiny:
        return GridConvergence((h1, h2, h3), (f1, f2, f3), "unchanged", None, f1, 0.0, spread)
    if abs(e32) <= tiny or e32 / e21 < 0.0:
        return GridConvergence((h1, h2, h3), (f1, f2, f3), "oscillating", None, None, None, spread)
    r21, r32 = h2 / h1, h3 / h2
    ratio = abs(e32 / e21)
    if ratio <= 1.0:  # the change grew as the spacing shrank: not converging (yet)
        return GridConvergence((h1, h2, h3), (f1, f2, f3), "diverging", None, None, None, spread)
    p = abs(math.log(ratio)) / math.log(r21)
    for _ in range(max_iterations):  # Celik et al. (2008) eqs 3b-3c, s = +1
        q = math.log((r21**p - 1.0) / (r32**p - 1.0)) if p > 0.0 else 0.0
        updated = abs(math.log(ratio) + q) / math.log(r21)
        if abs(updated - p) < 1e-10:
            p = updated
            break
        p = updated
    if p <= 0.0:
        return GridConvergence((h1, h2, h3), (f1, f2, f3), "monotone", p, None, None, spread)
    growth = r21**p - 1.0
    extrapolated = (r21**p * f1 - f2) / growth
    gci = SAFETY_FACTOR * abs(e21 / f1) / growth if f1 != 0.0 else math.inf
    return GridConvergence((h1, h2, h3), (f1, f2, f3), "monotone", p, extrapolated, gci, spread)
