"""Per-stage seconds of this engine's step against an older commit's, side by side.

    .venv/bin/python benchmarks/step_ab.py [--baseline 0fca541] [--sizes 10000,100000]
                                           [--size-3d 50000] [--steps 6] [--repeats 3]

The baseline commit is checked out into a temporary git worktree; for each size the
two engines run the same dam break alternately (baseline, current, baseline, ...) in
fresh processes, `--repeats` times each, and the fastest run of each is kept, so that
both see the same machine load. Seconds per step are the stepping only (scene set-up
excluded). Prints a per-stage table and the speed-up, and saves
benchmarks/output/step_ab.csv and step_ab.md (the table docs/performance.md quotes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)

CHILD = """
import json, sys, time
sys.path.insert(0, {bench!r})
from step_cost import dx_for
import engine
from engine import build_preset, run
dim, target, steps = {dim}, {target}, {steps}
scene = build_preset("dam_break", dx=dx_for(target, dim), dim=dim, t_end=10.0)
cpu = time.process_time()
summary = run(scene, max_steps=steps)
cpu = time.process_time() - cpu
print(json.dumps({{"engine": engine.__file__, "particles": summary.n_particles, "steps": summary.steps,
                   "cpu_per_step": cpu / summary.steps,
                   "stages": {{k: v / summary.steps for k, v in summary.stage_seconds.items()}}}}))
"""


def measure(source: Path, dim: int, target: int, steps: int) -> dict:
    code = CHILD.format(bench=str(HERE), dim=dim, target=target, steps=steps)
    env = dict(os.environ, PYTHONPATH=str(source))
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tempfile.gettempdir()
    )
    if done.returncode != 0:
        raise RuntimeError(f"run failed with {source}:\n{done.stderr[-2000:]}")
    row = json.loads(done.stdout.strip().splitlines()[-1])
    if not row["engine"].startswith(str(source)):
        raise RuntimeError(f"expected the engine from {source}, imported {row['engine']}")
    row["seconds_per_step"] = sum(row["stages"].values())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="0fca541", help="commit to compare with")
    parser.add_argument("--sizes", default="10000,100000")
    parser.add_argument("--size-3d", type=int, default=50000)
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    plan = [(2, int(s)) for s in args.sizes.split(",") if s] + ([(3, args.size_3d)] if args.size_3d else [])
    rows, lines = [], []
    with tempfile.TemporaryDirectory() as tmp:
        baseline = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(baseline), args.baseline],
            check=True,
            capture_output=True,
        )
        try:
            for dim, target in plan:
                best: dict[str, dict] = {}
                for _ in range(args.repeats):
                    for name, source in (("baseline", baseline), ("current", ROOT)):
                        row = measure(source, dim, target, args.steps)
                        if name not in best or row["seconds_per_step"] < best[name]["seconds_per_step"]:
                            best[name] = row
                old, new = best["baseline"], best["current"]
                stages = list(dict.fromkeys(list(old["stages"]) + list(new["stages"])))
                speedup = old["seconds_per_step"] / new["seconds_per_step"]
                title = f"{dim}D dam break, {new['particles']} particles"
                print(f"\n{title}, {args.steps} steps, best of {args.repeats}:")
                print(f"{'stage':>12} {'baseline s':>11} {'current s':>10} {'ratio':>6}")
                lines.append(f"\n**{title}** (best of {args.repeats}, seconds per step)\n")
                lines.append("| stage | " + args.baseline + " | current | ratio |\n|---|---|---|---|")
                for stage in stages + ["total"]:
                    a = old["seconds_per_step"] if stage == "total" else old["stages"].get(stage, 0.0)
                    b = new["seconds_per_step"] if stage == "total" else new["stages"].get(stage, 0.0)
                    ratio = a / b if b > 0 else float("nan")
                    print(f"{stage:>12} {a:>11.4f} {b:>10.4f} {ratio:>6.2f}")
                    lines.append(f"| {stage} | {a:.4f} | {b:.4f} | {ratio:.2f} |")
                    rows.append(
                        {
                            "dim": dim,
                            "particles": new["particles"],
                            "stage": stage,
                            "baseline_s": a,
                            "current_s": b,
                            "ratio": ratio,
                        }
                    )
                pss = new["particles"] / new["seconds_per_step"]
                print(
                    f"speed-up {speedup:.2f}x; current {pss:,.0f} particle-steps/s "
                    f"(baseline {old['particles'] / old['seconds_per_step']:,.0f}); "
                    f"CPU s/step {old['cpu_per_step']:.3f} -> {new['cpu_per_step']:.3f}"
                )
                lines.append(
                    f"\nspeed-up {speedup:.2f}x; {pss:,.0f} particle-steps/s "
                    f"(baseline {old['particles'] / old['seconds_per_step']:,.0f})"
                )
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(baseline)], capture_output=True
            )
    save_csv(rows, "step_ab.csv")
    stamp = time.strftime("%Y-%m-%d %H:%M")
    (OUTPUT / "step_ab.md").write_text(
        f"Measured {stamp} with `benchmarks/step_ab.py`\n" + "\n".join(lines) + "\n"
    )
    print(f"\nsaved {OUTPUT / 'step_ab.csv'} and {OUTPUT / 'step_ab.md'}")


if __name__ == "__main__":
    main()
