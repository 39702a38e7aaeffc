"""``dq collect``: collect a preset's demonstrations from the scripted operators into HDF5."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from dq_cli.progress import progress_columns


def collect(
    preset: str = typer.Option("square-mh", help="preset name (datasets/<name>.toml) or a recipe path"),
    out: Path = typer.Option(None, help="output HDF5 file [default: datasets/<preset>.hdf5]"),
    workers: int = typer.Option(1, min=1, help="worker processes"),
    seed: int = typer.Option(0, help="dataset seed: the same seed gives the same file"),
    episodes_per_operator: int = typer.Option(None, min=1, help="successful demos per operator [default: the preset's]"),
    keep_failures: bool = typer.Option(False, "--keep-failures",
                                       help="also write failed attempts (success=False, filter key 'failed')"),
    ray: str | None = typer.Option(None, "--ray", help="run attempts as Ray tasks: 'auto' or a cluster address"),
) -> None:
    """Collect a preset; rerunning the same command continues an interrupted file."""
    from dq_collect import collect as run_collect
    from dq_collect import load_recipe

    recipe = load_recipe(preset).scaled(episodes_per_operator)
    out = out or Path("datasets") / f"{recipe.name.replace('-', '_')}.hdf5"
    console = Console()
    console.print(
        f"[bold]{recipe.name}[/]: {len(recipe.operators)} operators x {recipe.episodes_per_operator} "
        f"demos -> {out} (seed {seed}, " + (f"Ray {ray}" if ray else f"{workers} worker{'s' if workers > 1 else ''}") + ")"
    )
    with Progress(*progress_columns("success {task.fields[rate]}"), console=console, transient=False) as bar:
        task = bar.add_task("demos kept", total=recipe.total_episodes, rate="-")

        def update(summary) -> None:
            bar.update(task, completed=summary.kept, rate=f"{summary.kept / max(summary.attempts, 1):.0%}")

        summary = run_collect(recipe, out, seed=seed, workers=workers, progress=update,
                              keep_failures=keep_failures, ray=ray)
        bar.update(task, completed=summary.kept)
    table = Table("tier", "kept", "attempts", "discarded", "success", "mean length")
    table.add_column("operator", no_wrap=True)
    for o in summary.operators:
        table.add_row(o.tier, str(o.kept), str(o.attempts), str(o.discarded),
                      f"{o.success_rate:.0%}", f"{o.mean_length:.0f}", o.operator)
    console.print(table)
    resumed = f", {summary.resumed_demos} were already there" if summary.resumed_demos else ""
    failed = f", {summary.failed_written} failed attempts kept (filter key 'failed')" if summary.failed_written else ""
    console.print(f"{summary.kept} demos in {out}{resumed}{failed}; {summary.wall_s:.1f} s, "
                  f"{summary.sim_steps} simulated steps")
    from dq_study.identity import dataset_digest

    console.print(f"content sha256: {dataset_digest(out)}")

