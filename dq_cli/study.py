"""``dq study CONFIG.toml``: run the curation study's experiment grid on any dataset and write its results."""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from dq_cli.progress import progress_columns


def _runner(spec: str | None, device: str, threads: int | None, prune_snapshots: bool):
    if spec is None:
        from dq_study.runner import PolicyRunner

        return PolicyRunner(device=device, threads=threads, prune_snapshots=prune_snapshots)
    if prune_snapshots:
        from dq_errors import InvalidArgument

        raise InvalidArgument(f"--prune-snapshots works with the default runner, not --runner {spec}")
    import importlib

    module, _, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), name)()
    except (ImportError, AttributeError, ValueError) as exc:
        raise typer.BadParameter(f"--runner {spec!r}: {exc}") from None


def study(
    config: Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="study config (TOML)")],
    out: Annotated[Path | None, typer.Option(help="results folder [default: studies/<study name>]")] = None,
    workers: Annotated[int, typer.Option(min=1, help="cells trained at once, each in its own process")] = 1,
    ray: Annotated[str | None, typer.Option(help="run cells as Ray tasks: auto, local, or HOST:PORT of a cluster")] = None,
    device: Annotated[str, typer.Option(help="training device: cpu, cuda or auto")] = "cpu",
    threads: Annotated[int | None, typer.Option(min=1, help="torch threads per cell [default: cores / workers]")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="check the config and data, list the cells, train nothing")] = False,
    report_only: Annotated[bool, typer.Option("--report-only", help="write the results of the cells done so far")] = False,
    runner: Annotated[str | None, typer.Option(help="a CellRunner class as module:Class [default: dq_study.runner:PolicyRunner]")] = None,
    architecture: Annotated[list[str] | None, typer.Option(metavar="NAME",
        help="run only this architecture's cells (repeat for several; e.g. the cheap BC-RNN column first)")] = None,
    condition: Annotated[list[str] | None, typer.Option(metavar="NAME",
        help="run only this condition's cells (repeat for several: they run in the order given)")] = None,
    adopt: Annotated[list[Path] | None, typer.Option(metavar="RUN_DIR",
        help="a training folder (dq train --out) to use as the training of the pending cell with its config, "
             "seed and data: copied in, then only evaluated (repeat for several)")] = None,
    import_results: Annotated[list[Path] | None, typer.Option("--import-results", metavar="RESULTS_JSON",
        exists=True, dir_okay=False,
        help="another run's results.json of this study: its finished cells whose keys (data, training config, seed, "
             "evaluation) equal cells here become their records, without training (repeat for several)")] = None,
    prune_snapshots: Annotated[bool, typer.Option("--prune-snapshots",
        help="once a cell is done, delete its training snapshots other than the evaluation epochs' (best, last "
             "and the resumable state stay; most of a Diffusion cell's disk); cells already done are pruned first")] = False,
) -> None:
    """Train and evaluate every (condition, architecture, seed) cell once, then write results.json,
    CSVs and index.html. Rerunning continues: finished cells are never rerun, failed ones are retried."""
    from dq_study.config import load_config
    from dq_study.study import prepare, write_results

    console = Console()
    if ray is not None and workers > 1 and ray != "local":
        raise typer.BadParameter("give --workers N or --ray ADDRESS, not both (--ray local uses --workers as its CPUs)")
    threads = threads or (max(1, (os.cpu_count() or 1) // workers) if workers > 1 else None)
    cell_runner = _runner(runner, device, threads, prune_snapshots)
    cfg = load_config(config)
    for given, have, what in ((architecture, cfg.architectures, "--architecture"), (condition, cfg.conditions, "--condition")):
        unknown = sorted(set(given or ()) - set(have))
        if unknown:
            from dq_errors import InvalidArgument

            raise InvalidArgument(f"{what} {', '.join(unknown)}: not in {config}; declared: {', '.join(have)}")
    def asked(spec) -> bool:
        return (not architecture or spec.architecture in architecture) and (not condition or spec.condition in condition)

    only = asked if architecture or condition else None
    order = (lambda spec: condition.index(spec.condition)) if condition else None
    out_dir = out or Path("studies") / cfg.name
    plan = prepare(config, out_dir, cell_runner, missing_ok=True)
    if plan.waiting:
        from dq_study.grid import plan as plan_cells

        needed = sorted({c.condition for c in plan_cells(cfg) if c.condition in plan.waiting and asked(c)})
        if needed and not (dry_run or report_only):  # refused as a missing file is, with its line
            from dq_study.config import StudyConfigError

            missing = set(plan.waiting.values())
            raise StudyConfigError(cfg.file, [cfg.problem(("datasets", name, "path"), f"no such file or folder: {d.path}")
                                              for name, d in cfg.datasets.items() if d.path in missing])
        console.print(f"[yellow]waiting for their data, not in the grid:[/] {', '.join(plan.waiting)} "
                      f"({'; '.join(sorted({str(p) for p in plan.waiting.values()}))}: no such file or folder)")
    grid = plan.grid
    if only is not None and not any(only(t.spec) for t in grid.tasks):
        from dq_errors import InvalidArgument

        raise InvalidArgument(f"no cell of {config} matches --architecture {architecture or 'any'} and "
                              f"--condition {condition or 'any'} (a condition with run = false has no cells)")
    for run_dir in adopt or ():
        task = grid.adopt(cell_runner, run_dir, only, dry_run=dry_run)
        console.print(f"{'would adopt' if dry_run else 'adopted'} {run_dir} as {task.spec.name}: "
                      "its evaluations are redone on the study's episodes")
    for results_file in import_results or ():
        from dq_study.importing import import_results as import_cells

        console.print(import_cells(grid, results_file, dry_run=dry_run).line(dry_run))
    pending = grid.pending(only, order)
    done = sum(1 for t in grid.tasks if (r := grid.record(t)) is not None and r.result.status == "done")
    distinct = len({t.key for t in grid.tasks})
    shared = f" ({distinct} distinct: equal cells train once)" if distinct < len(grid.tasks) else ""
    console.print(f"[bold]study {plan.config.name}[/]: {len(grid.tasks)} cells{shared}, {done} done, "
                  f"{len(pending)} to run{' (of those asked for)' if only else ''} -> {plan.out}")
    if dry_run:
        table = Table("cell", "demos", "key", "state")
        trained = getattr(cell_runner, "progress", None)  # the runner's "epoch 260 of 500", if it says
        for t in grid.tasks:
            rec = grid.record(t)
            state = rec.result.status if rec else "pending"
            if rec is not None and rec.result.details.get("imported_from"):
                state += " (imported)"
            if not state.startswith("done"):
                state = "running elsewhere" if grid.held_elsewhere(t) else state
                where = _trained(trained, t)
                state += f" ({where})" if where else ""
            table.add_row(t.spec.name, str(len(t.view)), t.key[:12], state)
        console.print(table)
        return
    if prune_snapshots:
        _prune_done(console, grid, cell_runner, only)
    start = time.perf_counter()
    failed = 0
    if not report_only and pending:
        with Progress(*progress_columns("failed {task.fields[failed]} {task.fields[now]}"), console=console) as bar:
            task = bar.add_task("cells", total=len(pending), failed=0, now="")
            stop = _show_running(bar, task, grid, cell_runner)

            def update(rec) -> None:
                nonlocal failed
                failed += rec.result.status == "failed"
                bar.update(task, advance=1, failed=failed)
                if rec.result.status == "failed":
                    console.print(f"[yellow]failed[/] {rec.spec.name}: {rec.result.reason}")

            try:
                grid.run(cell_runner, workers=workers, ray=ray, progress=update, only=only, order=order)
            finally:
                stop.set()
        if grid.busy:
            console.print(f"[yellow]{len(grid.busy)} cell(s) skipped: another process is running them "
                          f"({', '.join(t.spec.name for t in grid.busy[:3])}{' ...' if len(grid.busy) > 3 else ''})[/]")
    index = write_results(plan, wall_s=time.perf_counter() - start)
    _print_summary(console, index.parent)
    console.print(f"results: {index}")
    if failed:
        console.print(f"[yellow]{failed} cell(s) failed; rerun the same command to retry them[/]")
        raise typer.Exit(1)


SHOWN_RUNNING = 3  # cells the bar names (a Ray run has every cell in flight)


def _trained(trained, task) -> str | None:
    """The runner's progress of a cell (``epoch 260 of 500``); None when it cannot say."""
    if trained is None:
        return None
    try:
        return trained(task)
    except Exception:  # noqa: BLE001 - a state being replaced, a foreign file, a remote node's folder
        return None


def _show_running(bar: Progress, task, grid, cell_runner, every_s: float = 10.0) -> threading.Event:
    """Every ``every_s`` seconds, the bar's note names the running cells and how far their training
    got (the runner's ``progress``, when it has one); set the returned event to stop."""
    stop = threading.Event()
    trained = getattr(cell_runner, "progress", None)
    if trained is None:
        return stop

    def note() -> str:
        running = list(grid.running.values())
        parts = [f"{t.spec.name} {where}" if (where := _trained(trained, t)) else t.spec.name
                 for t in running[:SHOWN_RUNNING]]
        more = f"; +{len(running) - SHOWN_RUNNING} more" if len(running) > SHOWN_RUNNING else ""
        return "| " + "; ".join(parts) + more if parts else ""

    def poll() -> None:
        while not stop.wait(every_s):
            bar.update(task, now=note())

    threading.Thread(target=poll, name="dq-study-progress", daemon=True).start()
    return stop


def _prune_done(console: Console, grid, cell_runner, only) -> None:
    """Prune the snapshots of the cells already done (those asked for; each training folder once)."""
    from dq_errors import DQError

    removed = freed = 0
    seen: set[str] = set()
    for t in grid.tasks:
        rec = grid.record(t)
        if t.key in seen or rec is None or rec.result.status != "done" or (only is not None and not only(t.spec)):
            continue
        seen.add(t.key)
        try:
            pruned = cell_runner.prune(t)
        except DQError as exc:  # an unreadable training state: that cell keeps its files
            console.print(f"[yellow]not pruned[/] {t.spec.name}: {exc}")
            continue
        if pruned is not None:
            removed, freed = removed + len(pruned.removed), freed + pruned.freed_bytes
    console.print(f"pruned {removed} snapshot(s) of {len(seen)} done cell(s): {freed / 2**20:.0f} MiB freed")


def _print_summary(console: Console, out: Path) -> None:
    import pandas as pd

    from dq_study.analysis import mean_std

    s = pd.read_csv(out / "success.csv")
    table = Table("condition", "architecture", "success (mean ± std)", "seeds", "failed", "stage", title="success")
    def num(v: float, spec: str) -> str:
        return "-" if math.isnan(v) else format(v, spec)  # NaN: no finished seed

    for r in s.to_dict("records"):
        mean, std, stage = float(r["success_mean"]), float(r["success_std"]), float(r["stage_mean"])
        table.add_row(str(r["label"]), str(r["architecture"]),
                      mean_std(mean, std),
                      str(r["n_seeds"]), str(r["n_failed"]), num(stage, ".2f"))
    console.print(table)
