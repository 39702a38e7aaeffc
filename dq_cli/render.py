"""``dq render``: camera frames rendered from a dataset's stored states (:mod:`dq_rollouts.render`)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress

from dq_cli.progress import progress_columns

_COLUMNS = progress_columns("")


def render(
    dataset: Path = typer.Argument(..., help="robomimic HDF5 file with states (read only)"),
    cameras: str = typer.Option(..., "--cameras", help="comma-separated camera names, e.g. agentview,robot0_eye_in_hand"),
    size: int = typer.Option(84, min=1, help="frame height and width in pixels"),
    out: Path = typer.Option(..., "--out", help="output HDF5 file (rerun the same command to continue it)"),
    mask: str = typer.Option(None, "--mask", help="render only the demos of this filter key"),
    workers: int = typer.Option(1, min=1, help="local worker processes"),
    ray: str = typer.Option(None, "--ray", help="render demos as Ray tasks: 'auto' or a cluster address (the "
                            "dataset's path must be readable on every node)"),
    frames_per_chunk: int = typer.Option(1, min=1, help="frames per HDF5 chunk of the image arrays"),
) -> None:
    """Render camera frames from each demo's stored states (robomimic's dataset_states_to_obs) into a copy
    of the dataset: obs/<camera>_image and next_obs/<camera>_image added, uint8, gzip-compressed."""
    from dq_rollouts.render import RenderOptions, parse_cameras, render_dataset

    console = Console()
    opts = RenderOptions(cameras=parse_cameras(cameras), size=size, mask=mask, workers=workers, ray=ray,
                         frames_per_chunk=frames_per_chunk)
    with Progress(*_COLUMNS, console=console) as bar:
        task = bar.add_task("demos rendered", total=None)
        summary = render_dataset(dataset, out, opts,
                                 progress=lambda done, total: bar.update(task, completed=done, total=total))
    console.print(f"{summary.demos} demos with {', '.join(opts.cameras)} frames ({size}x{size}) in {out} "
                  f"({summary.resumed} were already there); {summary.frames} states rendered, {summary.wall_s:.1f} s")
