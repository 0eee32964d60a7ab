"""The hard cases of the stability suite: each a scene (built from a preset, then edited
where the case needs it) and the bound its density error must keep."""

from __future__ import annotations

from dataclasses import dataclass

from engine import build_preset, load_scene


@dataclass(frozen=True)
class Case:
    name: str
    scene: object
    density_bound: float  # max |rho/rho0 - 1| over interior fluid, every step
    slow: bool = False


def _edit(preset: str, change, **params):
    data = build_preset(preset, **params).model_dump()
    change(data)
    return load_scene(data)


def bore_on_fixed_girder_2d():
    return build_preset("bridge_washout", dx=0.5, girder="fixed", t_end=2.5)


def bore_on_fixed_girder_3d():
    return build_preset("bridge_washout", dim=3, dx=1.0, span=4.0, girder="fixed", t_end=2.0)


def dam_break_splash_back():
    # The front hits the far wall at t ~ 0.25 s, runs up it and falls back by ~0.7 s.
    return build_preset("dam_break", dx=0.146 / 20, t_end=0.8)


def light_body_rising_from_deep():
    return build_preset("floating_box", dx=0.025, density_ratio=0.2, depth=0.8, initial_draft=3.5, t_end=1.2)


def heavy_body_fast_entry():
    def change(data):
        data["domain"]["open_top"] = True  # the splash leaves through the top as spray

    return _edit("water_entry", change, dx=0.011, density=3000.0, entry_speed=6.0, t_end=0.25)


def released_girder_carried_to_the_ground():
    # The bearings give way at 1.55 s; by 4.5 s the girder has slid off the pier cap
    # onto the ground, about 20 m downstream.
    return build_preset("bridge_washout", dx=0.5, girder="bearing", t_end=4.5)


def thin_layer_over_a_floor(**params):
    def change(data):
        dx = data["numerics"]["dx"]
        water = data["blocks"][0]
        water["shape"]["hi"][-1] = 3 * dx  # three particles deep
        water["velocity"] = [1.0, 0.0]

    settings = {"dx": 0.02, "width": 0.6, "depth": 0.3, "t_end": 0.4, **params}
    return _edit("hydrostatic_tank", change, **settings)


def isolated_spray():
    def change(data):
        dx = data["numerics"]["dx"]
        for k, x in enumerate((0.1, 0.2, 0.3)):  # 0.1 m apart: no neighbours within 2.6 dx
            lo = [x, 0.36 + 0.03 * k]
            data["blocks"].append(
                {"name": f"drop{k}", "shape": {"kind": "box", "lo": lo, "hi": [lo[0] + dx, lo[1] + dx]}}
            )

    return _edit("hydrostatic_tank", change, dx=0.02, depth=0.3, t_end=0.4)


def flow_round_girder_corners():
    return build_preset("bridge_washout", dx=0.25, girder="fixed", t_end=1.9)


def largest_cfl():
    return build_preset("dam_break", dx=0.146 / 20, t_end=0.4, cfl=1.0)


CASES = [
    Case("bore_on_fixed_girder_2d", bore_on_fixed_girder_2d, 0.5),
    Case("bore_on_fixed_girder_3d", bore_on_fixed_girder_3d, 0.5, slow=True),
    Case("dam_break_splash_back", dam_break_splash_back, 0.5),
    Case("light_body_rising_from_deep", light_body_rising_from_deep, 0.5),
    Case("heavy_body_fast_entry", heavy_body_fast_entry, 0.5),
    Case("released_girder_carried_to_the_ground", released_girder_carried_to_the_ground, 0.5),
    Case("thin_layer_over_a_floor", thin_layer_over_a_floor, 0.5),
    Case("isolated_spray", isolated_spray, 0.5),
    Case("flow_round_girder_corners", flow_round_girder_corners, 0.5, slow=True),
    # At cfl 1 the front's impact in the far corner squeezes a few particles for 2-4 steps
    # (t = 0.27 s, up to 1.6 rho0), and how far is a lottery of the flow's details: over
    # 64 runs that differ only below the PPE tolerance (16 hierarchy rebuild intervals,
    # 8-23, each with four V-cycles: symmetric or forward/backward sweeps, coarse operators
    # kept or recomputed) its largest value had median 0.36, 95th percentile 0.53 and
    # maximum 0.75 (0.22-0.48 for the 16 of the engine before the recomputed operators),
    # so 0.5, set from one run at 0.33, failed about one run in sixteen by chance.
    Case("largest_cfl", largest_cfl, 0.8),
]
