"""``dq import lerobot DIR OUT.hdf5``: convert a LeRobot v3.0 dataset into a robomimic HDF5 file."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

import_app = typer.Typer(no_args_is_help=True, help="Read a dataset from another format.")


@import_app.command("lerobot")
def lerobot(
    src: Path = typer.Argument(..., help="LeRobot v3.0 / v2.1 dataset folder, or repo id user/name in LeRobot's cache"),
    out: Path = typer.Argument(..., help="output HDF5 file (must not exist unless --overwrite)"),
    no_sidecar: bool = typer.Option(False, "--no-sidecar", help="ignore DQ's sidecar and import only what LeRobot has"),
    overwrite: bool = typer.Option(False, help="replace OUT if it exists"),
) -> None:
    """Import from LeRobot v3.0 (exact for DQ's exports; says what a LeRobot-written dataset lacks)."""
    from dq_datasets.lerobot import import_lerobot
    from dq_datasets.locate import resolve_dataset

    console = Console()
    r = import_lerobot(resolve_dataset(src), out, use_sidecar=not no_sidecar, overwrite=overwrite)
    how = "exact (DQ sidecar)" if r.exact else "without a DQ sidecar"
    console.print(f"{r.episodes} episodes, {r.frames} frames -> {r.path}, {how}, in {r.seconds:.2f} s")
    for item in r.lacks:
        console.print(f"lacks: {item}")
    for note in r.notes:
        console.print(f"note: {note}")
