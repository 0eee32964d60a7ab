"""Print a dam-break run's surge front against Koshizuka & Oka (1996).

python -m engine.compare_front RUN_DIR
"""

from __future__ import annotations

import sys

from .results import open_store, read_series, stored_scene
from .validation import front_error


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m engine.compare_front RUN_DIR", file=sys.stderr)
        return 2
    try:
        root = open_store(args[0])
    except FileNotFoundError as exc:
        print(f"error: RUN_DIR: {exc}", file=sys.stderr)
        return 2
    scene = stored_scene(root)
    if scene.get("name") != "dam_break":
        print(
            f"error: RUN_DIR: {args[0]} holds a {scene.get('name')!r} run; the front is compared "
            "with Koshizuka & Oka's dam break only (isph run dam_break)",
            file=sys.stderr,
        )
        return 2
    column = scene["blocks"][0]["shape"]
    width = column["hi"][0] - column["lo"][0]
    T, simulated, reference, rms = front_error(
        read_series(root, "time"), read_series(root, "diagnostics/front_x"), width
    )
    print(
        f"status: {root.attrs['status']}   column width L = {width} m   dx = {scene['numerics']['dx']:.5g} m"
    )
    print(f"{'T = t sqrt(2g/L)':>18} {'x/L simulated':>14} {'x/L measured':>13}")
    for row in zip(T, simulated, reference):
        print(f"{row[0]:18.3f} {row[1]:14.3f} {row[2]:13.3f}")
    print(f"RMS error of x/L: {rms:.3f}  (Koshizuka & Oka 1996)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
