"""The `isph` command: list presets, show or run a scene."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from .errors import ResumeError, RunDirectoryError
from .presets import PRESETS, applies_note, build_preset, preset_parameters
from .scene import SceneError, load_scene


def parse_sets(pairs: list[str], option: str = "--set") -> dict[str, str]:
    """KEY=VALUE arguments as a dict of strings; the scene's models coerce and check the
    values, naming the field."""
    values = {}
    for pair in pairs:
        if "=" not in pair:
            raise SceneError(f"{option} {pair!r}: expected key=value")
        key, value = pair.split("=", 1)
        key = key.strip()
        if not key:
            raise SceneError(f"{option} {pair!r}: no name before '='; expected key=value")
        if key in values:
            raise SceneError(f"{option} {key}: given twice ({values[key]}, {value}); give it once")
        values[key] = value
    return values


def usable_directory(path_text: str, option: str = "--out", make: bool = False) -> Path:
    """The directory `path_text` names, or a SceneError saying why it cannot be written to
    (empty, a file, under a file, not permitted), before any work; with `make`, made
    (parents too) if it is not there."""
    if not path_text.strip():
        raise SceneError(f"{option}: an empty path; give the directory to write to")
    path = Path(path_text)
    if path.exists() and not path.is_dir():
        raise SceneError(f"{option}: {path} is a file, not a directory")
    blocking = next((parent for parent in path.parents if parent.exists() and not parent.is_dir()), None)
    if blocking is not None:
        raise SceneError(f"{option}: {blocking} is a file, so {path} cannot be made under it")
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not os.access(existing, os.W_OK | os.X_OK):
        raise SceneError(f"{option}: {existing} is not writable")
    if make:
        make_directory(path, option)
    return path


def make_directory(path: Path, option: str = "--out") -> None:
    """mkdir -p, its failure (a place where nothing can be made, such as /proc) as a SceneError."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError(f"{option}: cannot make {path} ({exc.strerror})") from None


def _scene_from_args(args):
    if args.scene is not None:
        if args.preset is not None:
            raise SceneError("give either a preset name or --scene FILE, not both")
        path = Path(args.scene)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise SceneError(f"--scene: no such file {path}") from None
        except IsADirectoryError:
            raise SceneError(f"--scene: {path} is a directory, not a scene file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"--scene: cannot read {path} ({exc})") from None
        except json.JSONDecodeError as exc:
            raise SceneError(f"--scene: {path} is not valid JSON ({exc})") from None
        if args.set:
            raise SceneError("--set applies to presets; edit the scene file instead")
        return load_scene(data)
    if args.preset is None:
        raise SceneError("give a preset name (see `isph presets`) or --scene FILE")
    return build_preset(args.preset, **parse_sets(args.set))


def cmd_presets(args) -> int:
    _print_presets(args.name)  # `isph presets | head`: main's BrokenPipeError handler
    return 0


def _print_presets(only: str | None = None) -> None:
    if only is not None and only not in PRESETS:
        raise SceneError(f"preset: unknown preset {only!r}; choose from {', '.join(PRESETS)}")
    for name, builder in PRESETS.items():
        if only is not None and name != only:
            continue
        doc = (builder.__doc__ or "").strip().splitlines()[0]
        print(f"{name}: {doc}")
        # A preset sets its own end time (t_end=None): show the one its defaults give.
        default_t_end = build_preset(name).t_end
        for spec in preset_parameters(name):
            units = f" [{spec.units}]" if spec.units else ""
            shown = _shown(spec.default)
            if spec.name == "t_end" and spec.default is None:
                shown = f"{_shown(default_t_end)} (the preset's own)"
            print(f"    {spec.name} = {shown}{units}  {spec.description}{applies_note(spec)}")
        print()


def _shown(value) -> str:
    """A default as a user would type it: floats to 6 significant digits, true/false as
    --set takes them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


def cmd_scene(args) -> int:
    scene = _scene_from_args(args)
    print(scene.model_dump_json(indent=2))
    return 0


class _TqdmProgress:
    """Progress bar over simulated time, with steps per second and ETA."""

    def __init__(self, t_end: float) -> None:
        self.t_end = t_end
        self.bar = None  # made at the first step, after the scene has passed its checks

    def _open(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=self.t_end,
            bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s simulated [{elapsed}<{remaining}{postfix}]",
            mininterval=0.5,
        )

    def __call__(self, info: dict) -> None:
        if self.bar is None:
            self._open()
        wall = max(info["wall_seconds"], 1e-9)
        self.bar.set_postfix_str(f"step {info['step']}, {info['step'] / wall:.1f} steps/s", refresh=False)
        self.bar.update(min(info["t"], self.bar.total) - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cmd_estimate(args) -> int:
    from .estimate import estimate

    scene = _scene_from_args(args)
    cost = estimate(scene)
    if args.json:
        # the machine's load is no part of the scene's estimate: a key of its own
        print(json.dumps(cost.as_dict() | {"machine_warnings": _machine_warnings()}, indent=2))
    else:
        print(f"estimate: {cost.describe()}")
        if cost.stage_shares:
            print(f"by stage (the study's mean shares, a rough guide): {cost.describe_stages()}")
        for warning in [*cost.warnings, *_machine_warnings()]:
            print(f"warning: {warning}")
    return 0


class _StopOnSignal:
    """SIGTERM or a first Ctrl-C stop the run cleanly between two steps (a checkpoint is
    written if the scene keeps them); a second Ctrl-C interrupts at once."""

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def __enter__(self):
        self._old = {sig: signal.signal(sig, self._handle) for sig in (signal.SIGTERM, signal.SIGINT)}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)

    def _handle(self, signum, frame) -> None:
        if self.signal_name is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal_name = signal.Signals(signum).name

    def check(self) -> None:
        if self.signal_name is not None:
            from .errors import RunStopped

            raise RunStopped(f"stopped by {self.signal_name}")


def _resume_scene(args):
    """The scene to resume: the one given (checked against the checkpoint) or the checkpoint's own."""
    from .checkpoint import load

    if args.preset is not None or args.scene is not None:
        return _scene_from_args(args)
    if args.set:
        raise SceneError(
            "--set: with --resume, also name the preset (or --scene) so that the settings can be "
            "checked against the checkpoint; a resumed run keeps the checkpoint's scene"
        )
    return load_scene(json.loads(load(Path(args.out)).scene_json))


def _check_out(out: Path, args) -> None:
    """A fresh run replaces an earlier one in `out` only when asked to (--overwrite)."""
    from .run_directory import run_entries

    if args.resume and args.overwrite:
        raise SceneError("--overwrite: not with --resume, which goes on with the run in --out")
    if (out / "sweep.json").exists():
        raise SceneError(f"--out: {out} holds a sweep (sweep.json); give a run another directory")
    found = run_entries(out)
    if found and not (args.resume or args.overwrite):
        raise SceneError(
            f"--out: {out} already holds a run ({', '.join(found)}); give --resume to go on with it, "
            "--overwrite to replace it, or another directory"
        )


def _check_threads(threads: int | None) -> None:
    if threads is not None and threads < 1:
        raise SceneError(f"--threads: must be at least 1, not {threads}")


def cmd_run(args) -> int:
    from .estimate import estimate
    from .run import run

    _check_threads(args.threads)
    scene = _resume_scene(args) if args.resume else _scene_from_args(args)
    out = usable_directory(args.out)
    _check_out(out, args)
    cost = estimate(scene)  # refuses a scene too large for the machine: then nothing is made
    make_directory(out)
    print(f"estimate: {cost.describe()}", file=sys.stderr)
    for warning in [*cost.warnings, *_machine_warnings()]:
        print(f"warning: {warning}", file=sys.stderr)
    bar = None if args.quiet else _TqdmProgress(scene.t_end)
    with _StopOnSignal() as stop:

        def progress(info: dict) -> None:
            stop.check()
            if bar is not None:
                bar(info)

        try:
            # the directory was checked above: a run there is replaced only with --overwrite
            summary = run(
                scene, out=out, progress=progress, resume=args.resume, threads=args.threads, overwrite=True
            )
        finally:
            if bar is not None:
                bar.close()
    report = summary.as_dict()
    figures, quality = summary.bodies, summary.quality
    print(json.dumps(report, indent=2))
    from .body_figures import describe
    from .run_quality import describe as describe_quality

    for name, row in figures.items():
        line = describe(name, row, scene.dim, t_end=summary.t, complete=summary.status == "complete")
        print(line, file=sys.stderr)
    if quality:
        print(describe_quality(quality), file=sys.stderr)
    print(_cost_line(summary, cost), file=sys.stderr)
    if summary.status != "complete":
        print(f"error: {summary.error}", file=sys.stderr)
        if summary.status == "stopped" and scene.output.checkpoint_interval is not None:
            print(f"resume with: isph run --resume --out {out}", file=sys.stderr)
        return 1
    return 0


def _machine_warnings() -> list[str]:
    from .workers import busy_machine_note

    note = busy_machine_note()
    return [note] if note else []


def _cost_line(summary, cost) -> str:
    """What the run took against its estimate: wall time, then peak memory."""
    line = f"cost: {summary.wall_seconds:.3g} s (estimate {cost.wall_seconds:.3g} s"
    if summary.status == "complete" and cost.wall_seconds > 0:
        line += f", {summary.wall_seconds / cost.wall_seconds:.2f} times it"
    line += ")"
    if summary.peak_memory_bytes:
        peak, estimated = summary.peak_memory_bytes / 1e6, cost.memory_bytes / 1e6
        line += f", peak memory {peak:.0f} MB (estimate {estimated:.0f} MB)"
    return line


def cmd_plot(args) -> int:
    from .plots import available_plots, plot_run

    directory = Path(args.directory)
    try:
        made = plot_run(directory, names=args.name or None)
    except FileNotFoundError as exc:
        raise SceneError(f"directory: {exc}") from None
    except KeyError as exc:
        raise SceneError(f"--name: {exc.args[0]}") from None
    for name, path in made.items():
        print(f"{name}: {path}")
    if not made:
        print(
            f"nothing to plot in {directory} (available: {', '.join(available_plots(directory)) or 'none'})"
        )
    return 0


def cmd_report(args) -> int:
    from .report import write_report

    try:
        path = write_report(Path(args.directory))
    except FileNotFoundError as exc:
        raise SceneError(f"directory: {exc}") from None
    print(f"report: {path}")
    return 0


def cmd_serve(args) -> int:
    try:
        from service.app import serve
        from service.settings import Settings
    except ImportError as exc:
        print(
            f"error: the service needs its extras: pip install 'isph-washout[service]' ({exc})",
            file=sys.stderr,
        )
        return 2
    overrides = {
        key: value
        for key, value in (
            ("host", args.host),
            ("port", args.port),
            ("data_dir", args.data_dir),
            ("workers", args.workers),
        )
        if value is not None
    }
    try:
        settings = Settings(**overrides)
    except ValueError as exc:
        from .scene import format_validation_error

        print(f"error: {format_validation_error(exc)}", file=sys.stderr)
        return 2
    serve(settings)
    return 0


def _parse_grid(pairs: list[str]) -> dict[str, list[str]]:
    grid: dict[str, list[str]] = {}
    for pair in pairs:
        key, sep, values = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SceneError(f"--grid {pair!r}: expected key=value1,value2,...")
        if key in grid:
            raise SceneError(f"--grid {key}: given twice; list all its values in one --grid")
        listed = [v.strip() for v in values.split(",")]
        if any(not v for v in listed):
            raise SceneError(f"--grid {pair!r}: an empty value; expected key=value1,value2,...")
        grid[key] = listed
    if not grid:
        raise SceneError("--grid: give at least one, as key=value1,value2,...")
    return grid


def cmd_sweep(args) -> int:
    import os

    try:
        from service.sweeps import clear_sweep, run_local, summary_table
    except ImportError as exc:
        print(
            f"error: sweeps need the service's extras: pip install 'isph-washout[service]' ({exc})",
            file=sys.stderr,
        )
        return 2
    if args.preset not in PRESETS:
        raise SceneError(f"preset: unknown preset {args.preset!r}; choose from {', '.join(PRESETS)}")
    if args.workers is not None and args.workers < 1:
        raise SceneError(f"--workers: must be at least 1, not {args.workers}")
    _check_threads(args.threads)
    grid = _parse_grid(args.grid)
    workers = args.workers or len(os.sched_getaffinity(0))
    common = parse_sets(args.set)
    swept = [key for key in grid if key in common]
    if swept:
        raise SceneError(f"--set {swept[0]}: also swept by --grid; give it in one place")
    out = usable_directory(args.out)
    from .run_directory import run_entries

    if run_entries(out):
        raise SceneError(
            f"--out: {out} holds a run ({', '.join(run_entries(out))}); give a sweep another directory"
        )
    held = [name for name in ("sweep.json", "summary.csv") if (out / name).exists()]
    if held and not args.overwrite:
        raise SceneError(
            f"--out: {out} already holds a sweep ({', '.join(held)}); give --overwrite to replace it "
            "(its cases' runs too), or another directory"
        )
    if held:
        clear_sweep(out)
    rows = run_local(args.preset, grid, common, out, workers, threads=args.threads)
    print(summary_table(rows))
    print(f"summary: {out / 'summary.csv'}", file=sys.stderr)
    return 0 if all(row["status"] == "successful" for row in rows) else 1


def cmd_purge(args) -> int:
    """Remove the results of the service's jobs finished more than --older-than days ago."""
    import time

    from service.purge import DAY_SECONDS, describe, purge_finished_before
    from service.settings import Settings
    from service.store import JobStore
    from service.worker import pid_alive

    if not args.older_than >= 0:
        print(f"error: --older-than: days must be >= 0, not {args.older_than}", file=sys.stderr)
        return 2
    settings = Settings(**({"data_dir": args.data_dir} if args.data_dir is not None else {}))
    if not settings.database.is_file():
        print(
            f"error: --data-dir: no job service data in {settings.data_dir} (no jobs.sqlite3)",
            file=sys.stderr,
        )
        return 2
    store = JobStore(settings.database)
    cutoff = time.time() - args.older_than * DAY_SECONDS
    done = purge_finished_before(store, settings.job_dir, cutoff, pid_alive, dry_run=args.dry_run)
    verb = "would purge" if args.dry_run else "purged"
    for purged in done:
        print(f"{verb} {describe(purged)}")
    total = sum(p.freed_bytes for p in done) / 1e6
    print(f"{verb} {len(done)} job(s) finished more than {args.older_than:g} days ago: {total:.1f} MB")
    return 0


def cmd_token(args) -> int:
    from service.auth import new_token

    token, line = new_token(args.owner)
    print(f"token (give it to {args.owner}; it is not stored): {token}")
    print(f"line for the tokens file (ISPH_TOKENS_FILE): {line}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="isph", description="Stabilized ISPH bridge-washout simulator")
    sub = parser.add_subparsers(dest="command", required=True)
    presets = sub.add_parser("presets", help="list presets and their parameters")
    presets.add_argument("name", nargs="?", help="one preset only")
    presets.set_defaults(func=cmd_presets)
    for name, func, help_text in (
        ("run", cmd_run, "run a preset or a scene file"),
        ("scene", cmd_scene, "print the resolved scene as JSON (for --scene)"),
        ("estimate", cmd_estimate, "particles, steps, wall time and memory a run would take"),
    ):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("preset", nargs="?", help="preset name (see `isph presets`)")
        p.add_argument("--scene", help="scene JSON file instead of a preset")
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="preset parameter (repeatable)",
        )
        if name == "run":
            p.add_argument("--out", required=True, help="output directory for results.zarr")
            p.add_argument(
                "--quiet",
                action="store_true",
                help="no progress bar (the estimate and the figures still print)",
            )
            p.add_argument(
                "--resume",
                action="store_true",
                help="continue from the checkpoint in --out (see checkpoint_interval)",
            )
            p.add_argument(
                "--overwrite",
                action="store_true",
                help="replace an earlier run in --out (its results.zarr, checkpoint, snapshots and plots)",
            )
            p.add_argument(
                "--threads",
                type=int,
                help="threads for the pair search and the pair sums (default: 2 where there are 2 cores)",
            )
        if name == "estimate":
            p.add_argument("--json", action="store_true", help="print the estimate as JSON")
        p.set_defaults(func=func)
    plot = sub.add_parser("plot", help="write PNG plots of a run (forces, motion, diagnostics, snapshot)")
    plot.add_argument("directory", help="the run's output directory (holding results.zarr)")
    plot.add_argument("--name", action="append", help="only this plot (repeatable), e.g. girder_force")
    plot.set_defaults(func=cmd_plot)
    report = sub.add_parser(
        "report",
        help="write DIR/report.html: the run's figures, verdicts, quality, cost and plots on one page",
    )
    report.add_argument("directory", help="the run's output directory (holding results.zarr)")
    report.set_defaults(func=cmd_report)
    serve = sub.add_parser("serve", help="start the HTTP job service (settings also from ISPH_* variables)")
    serve.add_argument("--host", help="address to listen on (default 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default 8000)")
    serve.add_argument("--data-dir", help="where jobs.sqlite3 and the job folders live (default isph-data)")
    serve.add_argument("--workers", type=int, help="jobs run at once (default: one per core)")
    serve.set_defaults(func=cmd_serve)
    sweep = sub.add_parser(
        "sweep", help="run a preset over a grid of parameter values, one process per case, and summarize"
    )
    sweep.add_argument("preset", help="preset name (see `isph presets`)")
    sweep.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a parameter and its values (repeatable): the cases are every combination",
    )
    sweep.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="parameter of every case (repeatable)"
    )
    sweep.add_argument(
        "--out", required=True, help="output directory: OUT/<case>/results.zarr, OUT/summary.csv"
    )
    sweep.add_argument(
        "--overwrite", action="store_true", help="replace an earlier sweep in --out (its cases' runs too)"
    )
    sweep.add_argument("--workers", type=int, help="cases run at once (default: one per core)")
    sweep.add_argument(
        "--threads", type=int, help="threads of each case (default: the cores shared among the cases at once)"
    )
    sweep.set_defaults(func=cmd_sweep)
    purge = sub.add_parser(
        "purge", help="remove the results of the service's finished jobs older than some days (records kept)"
    )
    purge.add_argument(
        "--older-than", type=float, required=True, metavar="DAYS", help="jobs finished more than DAYS ago"
    )
    purge.add_argument("--data-dir", help="the service's data directory (default ISPH_DATA_DIR or isph-data)")
    purge.add_argument("--dry-run", action="store_true", help="only list what would be removed")
    purge.set_defaults(func=cmd_purge)
    token = sub.add_parser("token", help="make a bearer token and its hashed line for a tokens file")
    token.add_argument("owner", help="who the token is for")
    token.set_defaults(func=cmd_token)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (SceneError, ResumeError, RunDirectoryError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `isph scene ... | head`: the reader has what it wanted
        # point stdout at /dev/null so that the interpreter's final flush does not fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
