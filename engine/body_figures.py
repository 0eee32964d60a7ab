"""The figures of each body's histories a user asks for first: the force on it, whether
its bearings held and where it ended up, read from a results store (also mid-run: the
rows whose time has been written).
"""

from __future__ import annotations

import math

import numpy as np

from .advice import BODY_MEASURE_TOLERANCE
from .effects.bodies import bearing_gives_way, lift_share, sliding_capacity
from .forces import DESIGN_WINDOW, IMPACT_FRACTION, IMPACT_WEIGHT_FLOOR, force_figures, held_force_mean
from .results import COMPONENT_LABELS, stored_scene, written_time
from .scene import Bearing


def _finite(value) -> float | None:
    return float(value) if math.isfinite(value) else None


def _finite_max(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def body_names(root) -> list[str]:
    if "bodies" not in root:
        return []
    return sorted(name for name, _ in root["bodies"].groups())


# Each body's single-valued figures, in the order body_figures gives them.
FIGURES = (
    "peak_force_x",
    "smoothed_peak_force_x",
    "impact_time",
    "impact_end",
    "impact_mean_force_x",
    "peak_uplift",
    "release_time",
    "release_force_x",
    "release_cause",
    "bearing_utilisation",
    "bearing_utilisation_time",
    "bearing_lift_utilisation",
    "peak_force_x_after_release",
    "unseated_time",
    "final_speed",
)


# The unit of each figure, and of final_displacement's and final_rotation's components.
FIGURE_UNITS = {
    "peak_force_x": "N/m in 2D, N in 3D",
    "smoothed_peak_force_x": "N/m in 2D, N in 3D",
    "impact_time": "s",
    "impact_end": "s",
    "impact_mean_force_x": "N/m in 2D, N in 3D",
    "peak_uplift": "N/m in 2D, N in 3D",
    "release_time": "s",
    "release_force_x": "N/m in 2D, N in 3D",
    "release_cause": "",  # text: sliding, lifting or overturning
    "bearing_utilisation": "1",
    "bearing_utilisation_time": "s",
    "bearing_lift_utilisation": "1",
    "peak_force_x_after_release": "N/m in 2D, N in 3D",
    "unseated_time": "s",
    "final_speed": "m/s",
    "final_displacement": "m",
    "final_rotation": "rad",
    "shape_weight": "1 (weight_ratio, utilisation), s (crossing_time)",
}


def rotation_labels(labels) -> tuple[str, ...]:
    """The rotation's components for the displacement's `labels`: y alone in a 2D x-z
    section, x, y and z in 3D."""
    return ("x", "y", "z") if "y" in labels else ("y",)


def empty_figures(motion: str | None, labels) -> dict:
    """A body's figures before its store holds any row: all None (`labels`: the
    displacement's components, x and z in 2D)."""
    return (
        {"motion": motion}
        | dict.fromkeys(FIGURES)
        | {
            "final_displacement": dict.fromkeys(labels),
            "final_rotation": dict.fromkeys(rotation_labels(labels)),
            "shape_weight": None,
        }
    )


def body_figures(root) -> dict[str, dict]:
    """{name: {peak_force_x, smoothed_peak_force_x, impact_time, impact_end,
    impact_mean_force_x, peak_uplift, release_time, release_force_x, bearing_utilisation,
    bearing_utilisation_time, peak_force_x_after_release, unseated_time, final_speed,
    final_displacement, final_rotation, shape_weight}} of every body in the
    store `root` (a zarr group, engine.results.open_store). None for what the store does not
    hold yet.

    The force figures (N/m in 2D, N in 3D) are those of the load the body carried where it
    stood: for a body whose bearings gave way, over the rows up to the release (what
    happens to the loose girder after it, tumbling and landing, is not the tsunami's load
    on its bearings; its largest force x is peak_force_x_after_release), else over the whole
    history: the largest force x, the largest of its running mean over
    engine.forces.DESIGN_WINDOW, its mean from the impact to the release or the last row
    (engine.forces.force_figures) and the largest force z. Then the first time `released` is
    1 (None while the bearings hold), the force x the bearings answered to then (the mean
    over their release window, engine.forces.held_force_mean), the bearings' largest share
    of their sliding capacity while they held (bearing_utilisation, from the rows recorded,
    with the same mean) and the time of that row (bearing_utilisation_time), when a released
    body fell off its seat (unseated_time, see `unseated_time`), and the body's
    speed (m/s), displacement (m: x, z in 2D; x, y, z in 3D) and rotation vector (rad: y
    in 2D; x, y, z in 3D) at the last row, with the body's `motion` (fixed, free, bearing);
    for a body on bearings whose particles weigh more than 5% off its shape, shape_weight
    (shape_weight_check: the verdict with the shape's weight), else None."""
    scene = stored_scene(root)
    motions = {b["name"]: b["motion"] for b in scene.get("bodies", [])}
    bearings = {b["name"]: b.get("bearing") for b in scene.get("bodies", [])}
    g = scene_gravity(scene)
    dx = float(scene.get("numerics", {}).get("dx", 0.0))
    measures = dict(root.attrs.get("bodies", {}))
    masses = {name: attrs.get("mass") for name, attrs in measures.items()}
    shape_masses = {name: attrs.get("shape_mass") for name, attrs in measures.items()}
    time = written_time(root)  # of a run still going, only the rows written whole
    n = time.size
    labels = ("x", "z") if int(root.attrs.get("dimension", 2)) == 2 else ("x", "y", "z")
    columns = [COMPONENT_LABELS.index(c) for c in labels]
    figures = {}
    for name in body_names(root):
        base = f"bodies/{name}"
        row = empty_figures(motions.get(name), labels)
        # a lone first row (a run that stopped in its first step) holds no figure yet
        if all(f"{base}/{q}" in root for q in ("force", "released", "displacement")) and n > 1:
            force = np.asarray(root[f"{base}/force"][:n])
            released = np.flatnonzero(np.asarray(root[f"{base}/released"][:n]) == 1.0)
            release_time = float(time[released[0]]) if released.size else None
            stood = rows_stood(released, n)
            bearing, mass = bearings.get(name), masses.get(name)
            streamwise = force_figures(
                time[:stood], force[:stood, 0], threshold=_impact_threshold(force[:stood, 0], mass, g)
            )
            if motions.get(name) == "bearing" and bearing is not None and mass is not None:
                settled = settled_bearing_force(time[:stood], force[:stood], bearing)
                held = slice(1, stood - 1) if released.size else slice(1, n)
                stood_shares = bearing_shares(settled, mass * g, bearing, labels)  # to the release row
                shares = stood_shares[held]
                # None rather than inf (a horizontal force against no capacity): the figures go
                # into JSON, which has no inf, and a held row cannot have it
                row["bearing_utilisation"] = _finite(float(np.nanmax(shares))) if shares.size else None
                # the time of the largest share, where there is one (no load: no time)
                if shares.size and np.isfinite(shares).any() and np.nanmax(shares) > 0.0:
                    closest = int(np.nanargmax(np.where(np.isfinite(shares), shares, -np.inf)))
                    row["bearing_utilisation_time"] = float(time[held][closest])
                lever = bearing_lever(measures.get(name, {}))
                pitch = settled_bearing_pitch(root, base, time[:stood], bearing)
                shape_mass = shape_masses.get(name)
                if weighs_off_its_shape(mass, shape_mass):
                    row["shape_weight"] = shape_weight_check(
                        time[:stood],
                        settled,
                        mass / shape_mass,
                        shape_mass * g,
                        bearing,
                        labels,
                        pitch,
                        lever,
                    )
                lifts = lift_shares(settled, pitch, mass * g, bearing, lever)
                row["bearing_lift_utilisation"] = (
                    _finite(float(np.nanmax(lifts[held]))) if lifts[held].size else None
                )
                if released.size:
                    row["release_force_x"] = _finite(settled[-1, 0])
                    row["release_cause"] = release_cause(
                        settled[-1],
                        pitch[-1],
                        mass * g,
                        bearing,
                        lever,
                        float(stood_shares[-1]),
                        float(lifts[-1]),
                    )
                    row["peak_force_x_after_release"] = _finite_max(force[stood:, 0])
                    drop = -np.asarray(root[f"{base}/displacement"][stood:n, COMPONENT_LABELS.index("z")])
                    row["unseated_time"] = unseated_time(time[stood:n], drop, dx)
            if f"{base}/velocity" in root:
                row["final_speed"] = _finite(
                    float(np.linalg.norm(np.asarray(root[f"{base}/velocity"][n - 1])))
                )
            last = np.asarray(root[f"{base}/displacement"][n - 1])
            if f"{base}/rotation" in root:
                turned = np.asarray(root[f"{base}/rotation"][n - 1])
                row["final_rotation"] = {
                    c: _finite(turned[COMPONENT_LABELS.index(c)]) for c in rotation_labels(labels)
                }
            row.update(
                peak_force_x=_finite(streamwise.peak),
                smoothed_peak_force_x=_finite(streamwise.smoothed_peak),
                impact_time=_finite(streamwise.impact_time),
                impact_end=_finite(streamwise.impact_end),
                impact_mean_force_x=_finite(streamwise.impact_mean),
                peak_uplift=_finite_max(force[:stood, 2]),
                release_time=release_time,
                final_displacement={c: _finite(last[k]) for c, k in zip(labels, columns)},
            )
        figures[name] = row
    return figures


# How a verdict line names the criterion the bearings gave way by (release_cause).
RELEASE_CAUSES = {
    "sliding": " by sliding",
    "lifting": " by lifting (both lines of bearings, or their net hold-down)",
    "overturning": " by overturning (the force's moment lifted one line of bearings)",
}


def _shares_text(sliding: float | None, lifting: float | None) -> str:
    """The verdict's words for the bearings' largest shares while they held, of their
    sliding capacity (bearing_utilisation) and of a line's hold-down (bearing_lift_utilisation,
    left out where no load lifted them): "at most 96% of their sliding capacity and 1% of
    their hold-down against lifting"; empty where there is neither."""
    parts = [f"{sliding:.0%} of their sliding capacity"] if sliding is not None else []
    if lifting is not None and lifting > 0.0:
        parts.append(f"{lifting:.0%} of their hold-down against lifting")
    return f"at most {' and '.join(parts)}" if parts else ""


def unseated_time(time: np.ndarray, drop: np.ndarray, dx: float) -> float | None:
    """The first of the rows after a release (times `time`, s) where the body's centre had
    dropped (`drop`, m, downward positive) more than one particle spacing `dx` (m) below
    where it stood: it had fallen off its seat (a pier cap, an abutment). Sliding on its seat
    or rocking moves it far less (the contact band is 2e-3 dx). None if it never did."""
    fell = np.flatnonzero(drop > dx)
    return float(time[fell[0]]) if fell.size else None


def weighs_off_its_shape(mass: float | None, shape_mass: float | None) -> bool:
    """Whether a body's particles weigh more than engine.advice.BODY_MEASURE_TOLERANCE off
    its shape (masses in kg, or kg/m in 2D; False where either is unknown)."""
    return bool(mass and shape_mass) and abs(mass / shape_mass - 1.0) > BODY_MEASURE_TOLERANCE


def shape_weight_check(
    time: np.ndarray,
    settled: np.ndarray,
    ratio: float,
    shape_weight: float,
    bearing: dict,
    labels,
    pitch: np.ndarray | None = None,
    lever: float = 0.0,
) -> dict:
    """{weight_ratio, utilisation, crossing_time} of a body on bearings whose particles'
    mass is `ratio` times its shape's: the bearings' verdict had the body its shape's weight
    (`shape_weight`, N or N/m), on the same settled force (`settled`, settled_bearing_force
    over the rows where it stood, up to and with the release, at times `time`): their largest
    share of that capacity (utilisation) and the first time it reached 1 (crossing_time, s;
    None if it never did). The run's release criterion and its bearing_utilisation use the
    particles' mass, so at a coarse dx (1.9 times the washout girder's weight at dx 1 m) its
    verdict is against a capacity off by as much; this says what the shape's weight would
    have given up to the run's release (after it the histories part). The share is the larger
    of the sliding one and the lifting one (lift_shares, with the settled moment about y
    `pitch` and the centre's height `lever` above the seat; none: no moment)."""
    pitch = np.zeros(settled.shape[0]) if pitch is None else pitch
    shares = np.maximum(
        bearing_shares(settled[1:], shape_weight, bearing, labels),
        lift_shares(settled[1:], pitch[1:], shape_weight, bearing, lever),
    )
    over = np.flatnonzero(shares >= 1.0)
    return {
        "weight_ratio": float(ratio),
        "utilisation": _finite(float(np.nanmax(shares))) if shares.size else None,
        "crossing_time": float(time[1:][over[0]]) if over.size else None,
    }


def scene_gravity(scene: dict) -> float:
    """The |g| of a stored scene's gravity effect (m/s^2), 0 without one."""
    return next((e["g"] for e in scene.get("effects", []) if e.get("kind") == "gravity"), 0.0)


def rows_stood(released: np.ndarray, n: int) -> int:
    """How many of n rows show the body where it stood: up to and with the first of the
    `released` rows (the indices where `released` is 1), all n if there is none."""
    return int(released[0]) + 1 if released.size else n


def settled_bearing_force(time: np.ndarray, force: np.ndarray, bearing: dict) -> np.ndarray:
    """The force the bearings answered to at each row (rows x components, N or N/m): its
    mean over their release_window (engine.forces.held_force_mean), each row's own force
    for a store written before the bearings had a window."""
    return held_force_mean(time, force, bearing.get("release_window", 0.0))


def settled_bearing_pitch(root, base: str, time: np.ndarray, bearing: dict) -> np.ndarray:
    """The moment about y (N m or N m/m, the store's moment y) the bearings answered to at
    each of the rows at `time`, its mean over their release window as settled_bearing_force
    takes the force's; zeros for a store without a moment history."""
    if f"{base}/moment" not in root:
        return np.zeros(time.size)
    moment = np.asarray(root[f"{base}/moment"][: time.size, 1:2])
    return held_force_mean(time, moment, bearing.get("release_window", 0.0))[:, 0]


def bearing_lever(measures: dict) -> float:
    """The height of a body's centre of mass above its bearings' seat (m), from the store's
    `bodies` attribute (its centre and seat z); 0 where a store has no seat (one written
    before bearings had a spacing, when the moment did not enter the criterion)."""
    centre, seat = measures.get("centre"), measures.get("seat")
    return float(centre[2] - seat) if centre is not None and seat is not None else 0.0


def lift_shares(
    settled: np.ndarray, pitch: np.ndarray, weight: float, bearing: dict, lever: float
) -> np.ndarray:
    """engine.effects.bodies.lift_share of each row: the share of a line of bearings'
    hold-down the settled load took off it (1: the line lifts), for settled forces (rows x
    x, y, z) and moments about y."""
    return np.asarray(
        lift_share(
            weight,
            settled[:, 0],
            settled[:, 2],
            pitch,
            lever,
            bearing.get("uplift_capacity", 0.0),
            bearing.get("spacing"),
        ),
        dtype=float,
    )


def release_cause(
    settled: np.ndarray,
    pitch: float,
    weight: float,
    bearing: dict,
    lever: float,
    sliding: float,
    lifting: float,
) -> str:
    """Which criterion the settled load of the release row broke (engine.effects.bodies.
    bearing_gives_way: sliding, lifting or overturning). Rows taken at an interval longer
    than the step can miss the step that broke it; the larger of the two shares at that row
    (`sliding`, `lifting`) then names it."""
    cause = bearing_gives_way(settled, weight, Bearing.model_validate(bearing), pitch, lever)
    if cause is not None:
        return cause
    if sliding >= lifting:
        return "sliding"
    return "overturning" if bearing.get("spacing") is not None else "lifting"


def horizontal_force(force: np.ndarray, labels) -> np.ndarray:
    """|F_h| of each row (x in 2D, |(x, y)| in 3D; N or N/m)."""
    return np.hypot(force[:, 0], force[:, 1]) if "y" in labels else np.abs(force[:, 0])


def bearing_shares(force: np.ndarray, weight: float, bearing: dict, labels) -> np.ndarray:
    """The share of their sliding capacity the bearings carried in each row of `force` (the
    force they answer to, N/m in 2D, N in 3D; rows x 3 components):
    |F_h| / (mu max(W - F_z, 0) + S), the release criterion's demand over its capacity
    (engine/effects/bodies.py), 1 at capacity; inf where a horizontal force meets no capacity."""
    horizontal = horizontal_force(force, labels)
    capacity = sliding_capacity(weight, force[:, 2], bearing["friction"], bearing["shear_capacity"])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(horizontal > 0, horizontal / capacity, 0.0)


def bearing_utilisation(force: np.ndarray, weight: float, bearing: dict, labels) -> float | None:
    """The largest of bearing_shares over the rows of `force`; None for no rows."""
    if force.shape[0] == 0:
        return None
    return _finite_or_inf(float(np.nanmax(bearing_shares(force, weight, bearing, labels))))


def _impact_threshold(force_x: np.ndarray, mass: float | None, g: float) -> float:
    """Where an impact starts: IMPACT_FRACTION of the largest |force|, but not below
    IMPACT_WEIGHT_FLOOR of the body's weight (round-off on a dry body is no impact)."""
    finite = np.abs(force_x[np.isfinite(force_x)])
    largest = float(finite.max()) if finite.size else 0.0
    floor = IMPACT_WEIGHT_FLOOR * mass * g if mass is not None else 0.0
    return max(IMPACT_FRACTION * largest, floor)


def _finite_or_inf(value: float) -> float | None:
    return value if math.isfinite(value) or value == math.inf else None


STILL_MOVING = 0.1  # m/s: a body faster than this at the end has not come to rest
SHOWN_ROTATION = 0.5  # degrees: a final rotation below this in every component goes unsaid
# Bearings that held within this share of their capacity could as well have given way: over
# cfl 0.2-0.3, ppe_rtol 1e-6-1e-7 and alpha 0.01-0.1 the 2D washout's settled force at dx 0.5
# m moved by about 6% either way, and bearings at 93-99% of it held in some runs, not others.
# Again at dx 0.25 m with a shear capacity of 50 kN/m (2026-12-25): over cfl 0.2, 0.25, 0.275
# and 0.3 they gave way, held at 98%, gave way, held at 96%. It covers the settings, not dx:
# from dx 0.25 to 0.125 m the fixed girder's smoothed peak fell 15% (engine/forces.py).
MARGINAL = 0.1


def _short_impact_text(row: dict) -> str:
    """A note where the impact lasted less than the running mean's window and that mean is
    below the impact's: every window then holds the dry time before the water came (a
    girder whose bearings gave way 0.058 s into its impact had a 0.1 s mean peak of
    76 kN/m against an impact mean of 129), so the impact mean is the figure to read."""
    lasted = row["impact_end"] - row["impact_time"]
    smoothed, impact = row.get("smoothed_peak_force_x"), row["impact_mean_force_x"]
    if lasted >= DESIGN_WINDOW or smoothed is None or not smoothed < impact:
        return ""
    return (
        f" (it lasted {lasted:.3f} s, less than the {DESIGN_WINDOW:g} s window, whose means take in the "
        "dry time before it: read the impact mean)"
    )


def describe(
    name: str,
    row: dict,
    dim: int,
    t_end: float | None = None,
    complete: bool = True,
) -> str:
    """One line of a body's figures for a person (kN/m in 2D, kN in 3D); `t_end` (s), the
    run's last time, tells how long the impact had lasted; a run that did not complete
    (`complete` False: stopped or failed) gives no verdict on bearings that had held.
    The row's `shape_weight` (a body whose particles weigh more than 5% off its shape) adds
    what the bearings' verdict would have been with the shape's weight, since the run's
    verdict is against a friction capacity off by as much."""
    weight_check = row.get("shape_weight")
    unit = "kN/m" if dim == 2 else "kN"

    def kilo(value: float | None) -> str:
        return "n/a" if value is None else f"{value / 1e3:.0f} {unit}"

    gave_way = row["motion"] == "bearing" and row["release_time"] is not None
    held = " while held" if gave_way else ""
    parts = [
        f"{name}: streamwise force{held} peak {kilo(row['peak_force_x'])}, "
        f"{DESIGN_WINDOW:g} s mean peak {kilo(row['smoothed_peak_force_x'])}"
    ]
    if row["impact_mean_force_x"] is not None:
        parts.append(
            f"mean {kilo(row['impact_mean_force_x'])} from the impact at t = {row['impact_time']:.3f} s "
            f"to t = {row['impact_end']:.3f} s{_short_impact_text(row)}"
        )
    elif row["impact_time"] is None and row["peak_force_x"] is not None and not gave_way:
        until = f" by t = {t_end:.3g} s" if t_end is not None else ""
        parts.append(f"no impact recorded{until} (the water did not reach it)")
    if row["motion"] == "bearing":
        if not gave_way:
            used, lifted = row["bearing_utilisation"], row.get("bearing_lift_utilisation")
            shares = _shares_text(used, lifted)
            share = f", {shares}" if shares else ""
            used = max((u for u in (used, lifted) if u is not None), default=None)
            if used is not None and used >= 1.0 - MARGINAL:
                share += (
                    f" (a marginal verdict: within {MARGINAL:.0%} of it, about what the solver's "
                    "settings move the settled force by; a change of dx moves it by more: "
                    "docs/accuracy-cost.md)"
                )
            share += _shape_weight_text(weight_check, gave_way=False)
            lasted = (
                f" through {t_end - row['impact_time']:.2f} s of impact (to the end of the run)"
                if t_end is not None and row["impact_time"] is not None
                else ""
            )
            closest = row.get("bearing_utilisation_time")
            if complete and t_end is not None and closest is not None and closest >= t_end - DESIGN_WINDOW:
                share += (
                    "; their load was still rising at the end of the run, so a longer run may see "
                    "them give way"
                )
            if complete:
                parts.append(f"bearings held{lasted}{share}")
            else:
                until = f" to t = {t_end:.3g} s" if t_end is not None else ""
                parts.append(f"bearings had held{until}{share} when the run ended early: no verdict")
        else:
            under, used = row["release_force_x"], row["bearing_utilisation"]
            force = f" under a settled streamwise force of {kilo(under)}" if under is not None else ""
            shares = _shares_text(used, row.get("bearing_lift_utilisation"))
            before = f" (before it: {shares})" if shares else ""
            before += _shape_weight_text(weight_check, gave_way=True)
            cause = RELEASE_CAUSES.get(row.get("release_cause"), "")
            parts.append(f"bearings gave way at t = {row['release_time']:.3f} s{cause}{force}{before}")
            # Up to the release the figures are bounded by what the bearings hold, not by the water.
            reached = (
                "the settled force has just reached the bearings' sliding capacity"
                if row.get("release_cause") in (None, "sliding")
                else "the settled load has just lifted a line of bearings (their hold-down, not their "
                "sliding capacity, was reached)"
            )
            parts.append(
                f"the force figures above stop at the release, where {reached}: the water's load on a "
                "girder that stays put is at least that (a run with it fixed gives it)"
            )
            if row.get("peak_force_x_after_release") is not None:
                parts.append(f"force peak after the release {kilo(row['peak_force_x_after_release'])}")
            if row.get("unseated_time") is not None:
                parts.append(f"it fell off its seat at t = {row['unseated_time']:.2f} s")
    moved = ", ".join(f"{c} = {v:+.3f} m" for c, v in row["final_displacement"].items() if v is not None)
    if moved:
        parts.append(f"final displacement {moved}")
    turned = {c: v for c, v in (row.get("final_rotation") or {}).items() if v is not None}
    if any(abs(math.degrees(v)) >= SHOWN_ROTATION for v in turned.values()):
        about = ", ".join(f"{math.degrees(v):+.1f} deg about {c}" for c, v in turned.items())
        parts.append(f"rotated {about}")
    speed = row.get("final_speed")
    if speed is not None and speed > STILL_MOVING:
        moving = f"still moving at {speed:.2f} m/s"
        if complete:
            parts.append(f"{moving} at the end: not where it comes to rest (run longer)")
        else:
            parts.append(f"{moving} when the run ended early")
    return "; ".join(parts)


def _shape_weight_text(check: dict | None, gave_way: bool) -> str:
    """The clause of a bearing verdict that says what the shape's weight would have given
    (the row's `shape_weight`); empty without one."""
    if not check:
        return ""
    ratio, used, crossed = check["weight_ratio"], check["utilisation"], check["crossing_time"]
    against = f"; against the shape's weight (the run's is {ratio:.2f} times it)"
    if crossed is not None:
        return f"{against} they would have given way at t = {crossed:.3f} s"
    share = (
        f"at most {used:.0%} of their capacity against sliding or lifting, whichever came nearer"
        if used is not None
        else "below their capacity"
    )
    if gave_way:
        held = f"{against} they would still have held up to the release ({share})"
        return f"{held}; this run cannot say for how long"
    return f"{against}, {share}"
