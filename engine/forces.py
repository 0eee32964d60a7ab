"""Figures of a force history that an engineer can design with.

A single step's force on a body is an impact spike: in the projection the pressure of the
water stopped by the body in one step rises as 1/dt and comes from a solve to a tolerance,
so the largest sampled value changes from run to run. What a structure answers to is the
force over a time comparable with its own response, so the figures here give, beside the
raw peak, the peak of the running mean over a window (DESIGN_WINDOW, 0.1 s by default:
shorter than the natural periods of bridge superstructures on bearings, 0.2 s and up,
and tens of time steps at the resolutions used) and the mean over the impact: to the
body's release where its bearings give way (the load they carried), else to the end.

How far each can be trusted, from the accuracy-cost study (docs/accuracy-cost.md, study of
2026-12-22 15:28, 2D bridge washout with the girder fixed, 3 s): at dx 0.5 m, over the ten
runs that differ only in the PPE tolerance, alpha and kernel, the one-step peak ranged
213-364 kN/m (a factor 1.7), the 0.1 s running mean's peak 152-233 kN/m and the impact mean
(to t_end) 109-143 kN/m; over dx 1, 0.5, 0.25 and 0.125 m the impact mean went 51, 128,
135, 116 kN/m and the smoothed peak 86, 191, 158, 135 kN/m, neither settling at every
refinement. The impact mean is the steadiest of the three, the one-step peak the least;
at 0.25 m the smoothed peak is still 17% above the 0.125 m run's. (The study of 2026-12-13
had given 237-895, 158-430 and 112-144 kN/m at 0.5 m.) The study's impact means start at
the first |f| above 1 kN/m (benchmarks/accuracy_cost.py); force_figures' default threshold,
5% of the peak, which `isph run` and the sweeps report, gives 55, 135, 135 and 116 kN/m.

The study does not vary the CFL number. Measured over it (review of 2026-12-25, same engine,
every other setting the default): at dx 0.5 m, over cfl 0.2, 0.225, 0.24, 0.25, 0.26, 0.27,
0.275, 0.28, 0.29 and 0.3, the smoothed peak was 191, 175, 161, 191, 171, 351, 612, 165, 160
and 210 kN/m, the 351 and 612 sustained bursts at the impact (540-1112 kN/m over 0.08 s at
0.275) in runs whose quality line was clean (bulk density error 1.7%, every solve within
tolerance); at 0.25 m, over the same cfl but 0.29 and ppe_rtol 1e-6 and 1e-8, it was
151-176 kN/m and the impact mean 128-136; at 0.125 m, over cfl 0.2, 0.25 and 0.3, 132-139
and 115-118 kN/m. The spread over the settings at one dx is smaller than the change with dx,
so it is no error bar; nor is a Richardson estimate on these levels: on the smoothed peak
(191, 158, 135 at 0.5, 0.25, 0.125 m) it gives an order of 0.5 and a fine-grid GCI of 51%,
on the impact mean (135, 135, 116) none, and on the one-step peak (296, 246, 227) a
tempting 6% that its own spread over cfl at 0.25 m (246-342) belies.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

DESIGN_WINDOW = 0.1  # s, the running mean's window for the smoothed peak
IMPACT_FRACTION = 0.05  # the impact starts where |f| first exceeds this share of its largest value
# A force below this share of the body's weight is no impact, whatever its share of the largest:
# a body the water never reached carries round-off (1e-13 N/m) that would otherwise make one.
IMPACT_WEIGHT_FLOOR = 1e-3


def running_mean(t: np.ndarray, f: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Trailing mean of f over `window` seconds at each sample time t_k >= t_0 + window:
    (1/window) integral of f from t_k - window to t_k, f taken linear between samples
    (which need not be evenly spaced), so the integral is exact for a piecewise-linear f:
    held_force_mean at the rows whose window is whole. Returns (times, means); both empty
    when the history is shorter than the window."""
    t, f = np.asarray(t, dtype=float), np.asarray(f, dtype=float)
    if t.size < 2 or t[-1] - t[0] < window:
        return np.empty(0), np.empty(0)
    later = t >= t[0] + window - 1e-12
    return t[later], held_force_mean(t, f, window)[later]


def held_force_mean(t: np.ndarray, f: np.ndarray, window: float) -> np.ndarray:
    """At each row k, the mean of f over the last `window` seconds, as the bearings see it
    (engine/effects/bodies.py): (1/T) integral of f from t_k - T to t_k, T = min(window,
    t_k - t_0), f taken linear between rows (so that the integral is exact for a
    piecewise-linear f); f_k itself for window 0 and at the first row. f: rows, or rows x
    components (N or N/m)."""
    t, f = np.asarray(t, dtype=float), np.asarray(f, dtype=float)
    if t.size < 2 or window <= 0.0:
        return f.copy()
    rows = f.reshape(t.size, -1)  # components as columns, one for a single series
    step = np.diff(t)
    integral = np.concatenate(
        [np.zeros((1, rows.shape[1])), np.cumsum(0.5 * (rows[1:] + rows[:-1]) * step[:, None], axis=0)]
    )
    span = np.minimum(window, t - t[0])  # T, the window's length at each row
    start = t - span
    j = np.clip(np.searchsorted(t, start, side="right") - 1, 0, t.size - 2)
    into = (start - t[j])[:, None]
    slope = (rows[j + 1] - rows[j]) / np.where(step[j] > 0, step[j], np.inf)[:, None]
    before = integral[j] + rows[j] * into + 0.5 * slope * into**2
    span = span[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        means = np.where(span > 0, (integral - before) / np.where(span > 0, span, 1.0), rows)
    return means.reshape(f.shape)


def centred_running_mean(t: np.ndarray, f: np.ndarray, window: float = DESIGN_WINDOW):
    """running_mean with each mean placed at the middle of its window (t_k - window/2), so
    that a plot lines it up with the force it averages."""
    times, means = running_mean(t, f, window)
    return times - 0.5 * window, means


def running_mean_peak(t: np.ndarray, f: np.ndarray, window: float = DESIGN_WINDOW) -> float:
    """Largest mean of f over any `window` seconds of the history (the whole history's mean
    when it is shorter than the window; NaN when it has fewer than two samples)."""
    t, f = np.asarray(t, dtype=float), np.asarray(f, dtype=float)
    if t.size < 2 or t[-1] <= t[0]:
        return float("nan")
    _times, means = running_mean(t, f, window)
    if means.size == 0:
        return float(np.trapezoid(f, t) / (t[-1] - t[0]))
    return float(means.max())


@dataclass(frozen=True)
class ForceFigures:
    """One force component's history summarised (its units, N/m in 2D or N in 3D)."""

    peak: float  # largest sampled value
    peak_time: float  # s
    smoothed_peak: float  # largest running mean over `window`
    window: float  # s
    impact_time: float  # s, first sample with |f| above the impact threshold (NaN: never)
    impact_mean: float  # mean from the impact to impact_end
    impact_end: float  # s, where the impact mean stops: `until` (a release) or the history's end

    def as_dict(self) -> dict:
        return asdict(self)


def force_figures(
    t: np.ndarray,
    f: np.ndarray,
    threshold: float | None = None,
    window: float = DESIGN_WINDOW,
    until: float | None = None,
) -> ForceFigures:
    """Peak, smoothed peak and impact mean of a force history f(t); the impact starts at the
    first sample with |f| > threshold (default: IMPACT_FRACTION of the largest |f|, which
    holds for any scale and for N/m or N alike).

    The impact mean is (1/(t_e - t_i)) integral of f from t_i to t_e, t_i the impact, t_e
    `until` (s; a body's release, after which the force is no longer what its bearings
    carried) or the history's end. With t_e the end it depends on how long the run goes
    on after the impact; bounded by the release it does not."""
    t, f = np.asarray(t, dtype=float), np.asarray(f, dtype=float)
    finite = np.isfinite(f)
    t, f = t[finite], f[finite]
    nan = float("nan")
    if f.size == 0:
        return ForceFigures(nan, nan, nan, window, nan, nan, nan)
    top = int(np.argmax(f))
    if threshold is None:
        threshold = IMPACT_FRACTION * float(np.abs(f).max())
    hit = np.flatnonzero(np.abs(f) > threshold)
    end = int(np.searchsorted(t, until, side="right")) if until is not None else t.size
    if hit.size and end > hit[0] + 1:
        start = hit[0]
        impact_time, impact_end = float(t[start]), float(t[end - 1])
        impact_mean = float(np.trapezoid(f[start:end], t[start:end]) / (impact_end - impact_time))
    else:
        impact_time, impact_mean, impact_end = nan, nan, nan
    return ForceFigures(
        peak=float(f[top]),
        peak_time=float(t[top]),
        smoothed_peak=running_mean_peak(t, f, window),
        window=window,
        impact_time=impact_time,
        impact_mean=impact_mean,
        impact_end=impact_end,
    )
