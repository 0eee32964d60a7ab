"""The engine side by side with PySPH (SISPH) and SPlisHSPlasH (DFSPH) on a 2D dam break.

    .venv/bin/python benchmarks/peers/run_peers.py [--skip-pysph] [--skip-splash] [--skip-ours]
                                                   [--threads 2] [--L 1.05] [--dx 0.015] [--t-end 1.0]

Runs, one after the other in one invocation, the same dam break (Koshizuka & Oka 1996
geometry: a column L wide and 2L high against the left wall of a tank 4L long, walls'
inner faces at x = 0, x = 4L, z = 0; L = 1.05 m and dx = 0.015 m give 70 x 140 = 9800
fluid particles) for t_end of simulated time with

* our engine (in this process, the project's .venv; NumPy/SciPy, single-threaded in
  practice: OMP/OpenBLAS/MKL threads are set to --threads but the hot paths do not use
  them),
* PySPH 1.0b2, scheme SISPH, through benchmarks/peers/pysph_dam_break.py (a wrapper of
  pysph.examples.dam_break_2d) with --openmp and OMP_NUM_THREADS = --threads,
* SPlisHSPlasH 2.19.0, DFSPH, through benchmarks/peers/splash_dam_break.py (headless,
  as `splash --no-gui`) with OMP_NUM_THREADS = --threads,

the peers in benchmarks/peers/.venv-peers (made by benchmarks/peers/setup_peers.sh).
Both peers run with OMP_WAIT_POLICY=PASSIVE: on this shared 2-core machine, OpenMP
threads that spin at barriers while another job holds the other core made PySPH three
times slower (--omp-wait-policy ACTIVE to measure that).

Wall time is the time loop only: the engine's RunSummary.wall_seconds, PySPH's
solver.solve() (compilation happens in setup, and a short warm-up run compiles first),
SPlisHSPlasH's timeStepNoGUI() loop after the first step (runSimulation() builds the
boundary's volume map before its first step, uncached in 2D: that and the first step
are set-up). Set-up seconds are reported beside it.

The front of every code is computed in this process the same way as the engine's
diagnostics/front_x (engine/diagnostics.py): the largest x of the fluid particles with
z <= floor + 2 dx, floor = (lowest initial fluid particle) - dx/2, x from the left wall's
face; for the peers from their output files (PySPH .npz, SPlisHSPlasH .vtk) every
--output-every seconds, then engine.validation.front_error(time, front_x, L).

Prints a table, writes benchmarks/output/peers.csv and benchmarks/output/peers_front.png.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
OUTPUT = ROOT / "benchmarks" / "output"
PEERS_VENV = HERE / ".venv-peers"
PEERS_PYTHON = PEERS_VENV / "bin" / "python"
GL_PRELOAD = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"
G = 9.81


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--L", type=float, default=1.05, help="column width L in m (default 1.05)")
    p.add_argument("--dx", type=float, default=0.015, help="particle spacing in m (default 0.015)")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated time in s (default 1.0)")
    p.add_argument("--threads", type=int, default=2, help="OpenMP threads of the peers (default 2)")
    p.add_argument("--output-every", type=float, default=0.01, help="s between fronts (default 0.01)")
    p.add_argument("--runs", type=Path, default=HERE / "runs", help="run directories (default peers/runs)")
    p.add_argument("--skip-ours", action="store_true", help="do not run the engine")
    p.add_argument("--skip-pysph", action="store_true", help="do not run PySPH (e.g. it failed to install)")
    p.add_argument("--skip-splash", action="store_true", help="do not run SPlisHSPlasH")
    p.add_argument(
        "--report-only", action="store_true", help="run nothing: rebuild the table, CSV and PNG from --runs"
    )
    p.add_argument(
        "--omp-wait-policy",
        default="PASSIVE",
        choices=["PASSIVE", "ACTIVE"],
        help="OMP_WAIT_POLICY of the peers",
    )
    return p.parse_args(argv)


ARGS = parse_args()
# before NumPy is imported: the engine's BLAS/OpenMP threads (if any) as many as the peers'
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(ARGS.threads)

import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(ROOT))
from engine import build_preset, run  # noqa: E402
from engine.results import open_store, read_series  # noqa: E402
from engine.validation import front_error, koshizuka_oka_front  # noqa: E402


class PeerError(RuntimeError):
    pass


# --- the front, as engine/diagnostics.py defines it ----------------------------------


def front_of(x: np.ndarray, z: np.ndarray, floor: float, dx: float) -> float:
    """Largest x of the fluid particles within 2 dx above the floor (NaN if none)."""
    near = z <= floor + 2.0 * dx
    return float(x[near].max()) if near.any() else math.nan


def floor_of(z0: np.ndarray, dx: float) -> float:
    """The engine's floor: the lowest initial fluid particle less half a spacing."""
    return float(z0.min()) - 0.5 * dx


# --- running -------------------------------------------------------------------------


def peer_env(threads: int, wait_policy: str) -> dict:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY=wait_policy)
    if os.path.exists(GL_PRELOAD):
        # pySPlisHSPlasH's import crashes on this machine's OpenGL library without it
        env["LD_PRELOAD"] = GL_PRELOAD
    return env


def check_peers(args) -> None:
    wanted = []
    if not args.skip_pysph:
        wanted.append(("PySPH", "import pysph, compyle", "--skip-pysph"))
    if not args.skip_splash:
        wanted.append(("SPlisHSPlasH", "import pysplishsplash", "--skip-splash"))
    if not wanted:
        return
    if not PEERS_PYTHON.exists():
        raise PeerError(
            f"no peers virtual environment at {PEERS_VENV}: run `bash benchmarks/peers/setup_peers.sh` "
            "first (about 7 minutes: PySPH builds from source), or pass --skip-pysph --skip-splash"
        )
    for name, code, flag in wanted:
        done = subprocess.run(
            [str(PEERS_PYTHON), "-c", code], env=peer_env(1, "PASSIVE"), capture_output=True, text=True
        )
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
            raise PeerError(
                f"{name} is not usable in {PEERS_VENV} ({last}): run `bash benchmarks/peers/setup_peers.sh` "
                f"again, or pass {flag} to run without it"
            )


def run_peer(cmd: list[str], env: dict, log: Path) -> None:
    with open(log, "w") as f:
        done = subprocess.run(cmd, env=env, stdout=f, stderr=subprocess.STDOUT, cwd=HERE)
    if done.returncode != 0:
        tail = log.read_text().strip().splitlines()[-15:]
        raise PeerError(
            f"{' '.join(cmd[:3])} ... failed (exit {done.returncode}); end of {log}:\n" + "\n".join(tail)
        )


def fresh(path: Path) -> Path:
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def run_ours(args, report_only: bool = False) -> dict:
    out = args.runs / "ours"
    if not report_only:
        if out.exists():
            shutil.rmtree(out)
        # a few steps first, as for the peers (nothing to compile: NumPy/SciPy)
        run(build_preset("dam_break", dx=args.dx, column_width=args.L, t_end=args.t_end), max_steps=3)
        scene = build_preset(
            "dam_break", dx=args.dx, column_width=args.L, t_end=args.t_end, history_interval=args.output_every
        )
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        summary = run(scene, out=out, overwrite=True)
        total = time.perf_counter() - t0
        if summary.status != "complete":
            raise PeerError(f"our engine's run {summary.status}: {summary.error}")
        extra = {
            "setup_seconds": total - summary.wall_seconds,
            "load_before": load0,
            "load_after": os.getloadavg()[0],
        }
        (out / "benchmark.json").write_text(json.dumps(extra))
    return read_ours(args, out)


def read_ours(args, out: Path) -> dict:
    try:
        root = open_store(out)
    except FileNotFoundError as exc:
        raise PeerError(f"{exc}: run without --report-only first") from None
    if root.attrs.get("status") != "complete":
        raise PeerError(f"our engine's run in {out} is {root.attrs.get('status')}")
    extra = json.loads((out / "benchmark.json").read_text()) if (out / "benchmark.json").exists() else {}
    t, front = read_series(root, "time"), read_series(root, "diagnostics/front_x")
    dts = read_series(root, "diagnostics/dt")
    iters = read_series(root, "diagnostics/ppe_iterations")
    n_fluid = read_series(root, "diagnostics/n_fluid")
    steps = int(root.attrs["steps"])
    return {
        "code": "ours (engine ISPH)",
        "how": "in-process NumPy/SciPy, 1 thread in practice; CFL 0.25 adaptive dt",
        "threads": 1,
        "n_fluid": int(n_fluid[0]),
        "n_fluid_end": int(n_fluid[-1]),
        "n_total": int(root.attrs["n_particles"]) + int(n_fluid[0] - n_fluid[-1]),
        "steps": steps,
        "wall_seconds": float(root.attrs["wall_seconds"]),
        "setup_seconds": extra.get("setup_seconds", math.nan),
        "mean_dt": float(t[-1]) / steps,
        "ppe_iterations": float(np.mean(iters[1:])) if iters.size > 1 else math.nan,
        "final_dt": float(dts[-1]),
        "time": t,
        "front_x": front,
        "load_before": extra.get("load_before", math.nan),
        "load_after": extra.get("load_after", math.nan),
    }


def run_pysph(args, report_only: bool = False) -> dict:
    out = args.runs / "pysph"
    if report_only:
        return read_pysph(args, out)
    runs = args.runs
    env = peer_env(args.threads, args.omp_wait_policy)
    script = str(HERE / "pysph_dam_break.py")
    common = ["--L", repr(args.L), "--dx", repr(args.dx), "--openmp"]
    dt = 0.125 * 1.3 * args.dx / math.sqrt(2 * G * 2 * args.L)
    warm = fresh(runs / "pysph_warmup")
    print("  PySPH warm-up (compiles the scheme at its first run: 1-2 minutes)", flush=True)
    run_peer(
        [
            str(PEERS_PYTHON),
            script,
            *common,
            "--tf",
            repr(5 * dt),
            "--disable-output",
            "--summary",
            str(warm / "summary.json"),
            "-d",
            str(warm),
        ],
        env,
        warm / "log.txt",
    )
    out = fresh(runs / "pysph")
    load0 = os.getloadavg()[0]
    _load_note(out, load0)
    run_peer(
        [
            str(PEERS_PYTHON),
            script,
            *common,
            "--tf",
            repr(args.t_end),
            "--output-every",
            repr(args.output_every),
            "--summary",
            str(out / "summary.json"),
            "-d",
            str(out),
        ],
        env,
        out / "log.txt",
    )
    _load_note(out, load0, os.getloadavg()[0])
    return read_pysph(args, out)


def _load_note(out: Path, before: float, after: float | None = None) -> None:
    (out / "load.json").write_text(json.dumps({"load_before": before, "load_after": after}))


def _load_read(out: Path) -> dict:
    try:
        return json.loads((out / "load.json").read_text())
    except (OSError, ValueError):
        return {"load_before": math.nan, "load_after": math.nan}


def read_pysph(args, out: Path) -> dict:
    if not (out / "summary.json").exists():
        raise PeerError(f"no PySPH run in {out}: run without --report-only first")
    s = json.loads((out / "summary.json").read_text())
    t, front = [], []
    floor = None
    for f in sorted(out.glob("pysph_dam_break_*.npz")):
        with np.load(f, allow_pickle=True) as d:
            solver = d["solver_data"].item()
            fluid = d["particles"].item()["fluid"]["arrays"]
        if floor is None:  # the first file is iteration 0
            floor = floor_of(fluid["y"], args.dx)
        t.append(float(solver["t"]))
        front.append(front_of(fluid["x"], fluid["y"], floor, args.dx))
    if not t:
        raise PeerError(f"PySPH wrote no output files in {out}")
    return {
        "code": "PySPH 1.0b2 SISPH",
        "how": f"--openmp, OMP_NUM_THREADS={args.threads}; fixed dt = 0.125 h/vref",
        "threads": args.threads,
        "n_fluid": s["n_fluid"],
        "n_fluid_end": s["n_fluid"],  # no particle is removed
        "n_total": s["n_fluid"] + s["n_boundary"],
        "steps": s["steps"],
        "wall_seconds": s["loop_seconds"],
        "setup_seconds": s["setup_seconds"],
        "mean_dt": s["t"] / s["steps"],
        "ppe_iterations": s["ppe_iterations_mean"],
        "final_dt": s["dt"],
        "time": np.array(t),
        "front_x": np.array(front),
        **_load_read(out),
    }


def read_vtk_points(path: Path) -> np.ndarray:
    """Positions (n, 3) from a legacy binary VTK file (big-endian float32 POINTS)."""
    data = path.read_bytes()
    key = b"POINTS "
    start = data.index(key)
    eol = data.index(b"\n", start)
    n, kind = data[start + len(key) : eol].split()[:2]
    dtype = {b"float": ">f4", b"double": ">f8"}[kind]
    return np.frombuffer(data, dtype=dtype, count=3 * int(n), offset=eol + 1).reshape(-1, 3)


def run_splash(args, report_only: bool = False) -> dict:
    runs = args.runs
    if report_only:
        return read_splash(args, runs / "splash")
    env = peer_env(args.threads, args.omp_wait_policy)
    script = str(HERE / "splash_dam_break.py")
    work = runs / "splash"
    work.mkdir(parents=True, exist_ok=True)
    common = ["--L", repr(args.L), "--dx", repr(args.dx), "--workdir", str(work)]
    # no warm-up: nothing is compiled at run time, and the boundary's volume map, which
    # SPlisHSPlasH builds before the first step and does not cache for 2D scenes, is
    # built (with the first step) outside the timed loop by splash_dam_break.py
    for old in ("out", "summary.json"):
        if (work / old).exists():
            shutil.rmtree(work / old) if (work / old).is_dir() else (work / old).unlink()
    load0 = os.getloadavg()[0]
    _load_note(work, load0)
    run_peer(
        [
            str(PEERS_PYTHON),
            script,
            *common,
            "--tf",
            repr(args.t_end),
            "--fps",
            repr(1.0 / args.output_every),
            "--summary",
            str(work / "summary.json"),
        ],
        env,
        work / "log.txt",
    )
    _load_note(work, load0, os.getloadavg()[0])
    return read_splash(args, work)


def read_splash(args, work: Path) -> dict:
    if not (work / "summary.json").exists():
        raise PeerError(f"no SPlisHSPlasH run in {work}: run without --report-only first")
    s = json.loads((work / "summary.json").read_text())
    x0 = np.load(work / "initial_positions.npy")
    floor = floor_of(x0[:, 1], args.dx)
    steps = np.array(s["step_times"])
    frames = sorted(
        (work / "out" / "vtk").glob("ParticleData_Fluid_*.vtk"), key=lambda p: int(p.stem.rsplit("_", 1)[1])
    )
    # frame k is written after the first step that ends at t >= (k - 1)/fps
    t, front = [0.0], [front_of(x0[:, 0], x0[:, 1], floor, args.dx)]
    for f in frames:
        k = int(f.stem.rsplit("_", 1)[1])
        after = np.nonzero(steps >= (k - 1) / s["fps"] - 1e-12)[0]
        if after.size == 0:
            continue
        x = read_vtk_points(f)
        t.append(float(steps[after[0]]))
        front.append(front_of(x[:, 0], x[:, 1], floor, args.dx))
    iters = _splash_iterations(work / "log.txt")
    return {
        "code": "SPlisHSPlasH 2.19.0 DFSPH",
        "how": f"OMP_NUM_THREADS={args.threads}; CFL adaptive dt (factor 1, max 5 ms)",
        "threads": args.threads,
        "n_fluid": s["n_fluid"],
        "n_fluid_end": s["n_fluid"],  # no particle is removed
        "n_total": s["n_fluid"] + s["n_boundary"],
        "steps": s["steps"],
        "timed_steps": s["timed_steps"],
        "wall_seconds": s["loop_seconds"],
        "setup_seconds": s["setup_seconds"],
        "mean_dt": s["t"] / s["steps"],
        "ppe_iterations": iters,
        "final_dt": float(np.diff(steps)[-1]) if steps.size > 1 else math.nan,
        "time": np.array(t),
        "front_x": np.array(front),
        **_load_read(work),
    }


def _splash_iterations(log: Path) -> float:
    """Mean DFSPH pressure iterations per step, from the simulator's closing statistics."""
    for line in log.read_text().splitlines():
        if line.startswith("Average number: DFSPH - iterations:"):
            return float(line.split(":")[-1])
    return math.nan


# --- report --------------------------------------------------------------------------


def add_front_error(row: dict, L: float) -> None:
    T, simulated, measured, rms = front_error(row["time"], row["front_x"], L)
    row.update(front_rms=rms, T_ref=T, front_at_ref=simulated)


def table(rows: list[dict]) -> str:
    head = (
        f"{'code':<27} {'fluid':>6} {'total':>6} {'steps':>6} {'wall s':>8} {'setup s':>8} "
        f"{'p-steps/s':>10} {'mean dt ms':>10} {'PPE it':>6} {'front RMS':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['code']:<27} {r['n_fluid']:>6} {r['n_total']:>6} {r['steps']:>6} {r['wall_seconds']:>8.1f} "
            f"{r['setup_seconds']:>8.1f} {r['particle_steps_per_second']:>10.0f} {1e3 * r['mean_dt']:>10.3f} "
            f"{r['ppe_iterations']:>6.1f} {r['front_rms']:>9.3f}"
        )
    return "\n".join(lines)


def ratios(rows: list[dict]) -> tuple[list[str], dict]:
    ours = next((r for r in rows if r["code"].startswith("ours")), None)
    out, flat = [], {}
    if ours is None:
        return out, flat
    targets = {"PySPH": 0.5, "SPlisHSPlasH": 2.0}
    for r in rows:
        if r is ours:
            continue
        key = r["code"].split()[0]
        wall = ours["wall_seconds"] / r["wall_seconds"]
        err = ours["front_rms"] / r["front_rms"] if r["front_rms"] > 0 else math.inf
        limit = targets.get(key, 1.0)
        met = wall <= limit and err <= 1.0 + 1e-9
        out.append(
            f"ours/{key:<13} wall {wall:6.3f} (target <= {limit:g})   front RMS {err:6.3f} (target <= 1)"
            f"   -> {'met' if met else 'NOT met'}"
        )
        flat[f"ours_over_{key}_wall"] = wall
        flat[f"ours_over_{key}_front_rms"] = err
    return out, flat


def save_csv(rows: list[dict], flat: dict, path: Path, args) -> None:
    fields = [
        "code",
        "how",
        "threads",
        "n_fluid",
        "n_fluid_end",
        "n_total",
        "steps",
        "wall_seconds",
        "setup_seconds",
        "particle_steps_per_second",
        "fluid_particle_steps_per_second",
        "timed_steps",
        "mean_dt",
        "final_dt",
        "ppe_iterations",
        "front_rms",
        "wall_ratio_ours_over_this",
        "front_rms_ratio_ours_over_this",
        "load_before",
        "load_after",
        "L",
        "dx",
        "t_end",
    ]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            key = r["code"].split()[0]
            r = dict(r, L=args.L, dx=args.dx, t_end=args.t_end)
            r["wall_ratio_ours_over_this"] = flat.get(f"ours_over_{key}_wall", "")
            r["front_rms_ratio_ours_over_this"] = flat.get(f"ours_over_{key}_front_rms", "")
            w.writerow({k: (round(v, 6) if isinstance(v, float) else v) for k, v in r.items() if k in fields})


def save_plot(rows: list[dict], L: float, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    scale = math.sqrt(2 * G / L)
    for r in rows:
        ax.plot(r["time"] * scale, r["front_x"] / L, label=f"{r['code']} (RMS {r['front_rms']:.3f})")
    ref = koshizuka_oka_front()
    ax.plot(ref[:, 0], ref[:, 1], "ko", label="Koshizuka & Oka 1996 (experiment)")
    T_end = max(float(r["time"][-1]) * scale for r in rows)
    ax.set_xlim(0.0, 1.02 * T_end)
    ax.axhline(4.0, color="0.6", lw=0.8, ls="--")
    ax.text(0.02 * T_end, 4.03, "far wall (4L)", color="0.4", fontsize=8)
    ax.axvspan(ref[-1, 0], 1.02 * T_end, color="0.92", zorder=0)
    ax.set_xlabel(r"$T = t\,\sqrt{2g/L}$")
    ax.set_ylabel(r"front $x/L$")
    ax.set_ylim(0.9, 4.25)
    ax.set_title(
        f"2D dam break, L = {L} m, dx = {rows[0]['dx']} m (grey: beyond the experiment, not scored)",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main() -> int:
    args = ARGS
    args.runs = args.runs.resolve()
    try:
        if not args.report_only:
            check_peers(args)
    except PeerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.runs.mkdir(parents=True, exist_ok=True)
    OUTPUT.mkdir(parents=True, exist_ok=True)
    nx, nz = round(args.L / args.dx), round(2 * args.L / args.dx)
    print(
        f"dam break: L = {args.L} m, column {nx} x {nz} = {nx * nz} fluid particles at dx = {args.dx} m, "
        f"tank 4L, t_end = {args.t_end} s (T = {args.t_end * math.sqrt(2 * G / args.L):.2f}), "
        f"peers' threads {args.threads}, OMP_WAIT_POLICY={args.omp_wait_policy}",
        flush=True,
    )
    plan = [
        ("ours", run_ours, args.skip_ours),
        ("PySPH", run_pysph, args.skip_pysph),
        ("SPlisHSPlasH", run_splash, args.skip_splash),
    ]
    rows, failed = [], []
    for name, fn, skip in plan:
        if skip:
            continue
        print(f"{'reading' if args.report_only else 'running'} {name} ...", flush=True)
        start = time.perf_counter()
        try:
            row = fn(args, report_only=args.report_only)
        except PeerError as exc:
            print(f"error: {name}: {exc}", file=sys.stderr)
            failed.append(name)
            continue
        row["dx"] = args.dx
        timed = row.get("timed_steps", row["steps"])  # SPlisHSPlasH: the first step is not timed
        row["particle_steps_per_second"] = row["n_total"] * timed / row["wall_seconds"]
        row["fluid_particle_steps_per_second"] = row["n_fluid"] * timed / row["wall_seconds"]
        add_front_error(row, args.L)
        rows.append(row)
        print(
            f"  {name}: {row['steps']} steps in {row['wall_seconds']:.1f} s "
            f"(+{row['setup_seconds']:.1f} s set-up, {time.perf_counter() - start:.0f} s in all), "
            f"front RMS {row['front_rms']:.3f}",
            flush=True,
        )
    if not rows:
        return 1
    print()
    print(table(rows))
    lines, flat = ratios(rows)
    if lines:
        print()
        print("\n".join(lines))
    T = rows[0]["T_ref"]
    print()
    print("front x/L at the reference times (T = t sqrt(2g/L)):")
    print(f"{'T':>6} {'experiment':>10} " + " ".join(f"{r['code'].split()[0]:>12}" for r in rows))
    measured = koshizuka_oka_front()[: len(T), 1]
    for k, Tk in enumerate(T):
        print(f"{Tk:6.3f} {measured[k]:10.3f} " + " ".join(f"{r['front_at_ref'][k]:12.3f}" for r in rows))
    print(
        "particle-steps/s counts all particles a code moves or sums over (fluid and wall particles); "
        "SPlisHSPlasH's walls are a volume map, not particles."
    )
    save_csv(rows, flat, OUTPUT / "peers.csv", args)
    save_plot(rows, args.L, OUTPUT / "peers_front.png")
    print(f"wrote {OUTPUT / 'peers.csv'} and {OUTPUT / 'peers_front.png'}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
