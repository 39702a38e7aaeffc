"""``dq export lerobot FILE OUT``: write a robomimic HDF5 file (or one filter key) as a LeRobot v3.0 dataset."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

export_app = typer.Typer(no_args_is_help=True, help="Write a dataset in another format.")


@export_app.command("lerobot")
def lerobot(
    file: Path = typer.Argument(..., help="robomimic HDF5 file", exists=True, dir_okay=False),
    out: Path = typer.Argument(..., help="output folder (must not exist unless --overwrite)"),
    mask: str = typer.Option(None, "--mask", "-m", help="export only the demos of this filter key"),
    state_key: list[str] = typer.Option(None, "--state-key", "-s", help="obs key of observation.state (repeat; default: robomimic's low-dim policy keys)"),
    task: str = typer.Option(None, help="task text [default: a sentence for the env]"),
    fps: int = typer.Option(None, min=1, help="frames per second [default: env_kwargs.control_freq]"),
    float32: bool = typer.Option(False, "--float32", help="float32 features (LeRobot's usual); the float64 originals go to the sidecar"),
    no_images: bool = typer.Option(False, "--no-images", help="keep image observations in the sidecar only"),
    images_as: str = typer.Option("video", "--images-as", help="camera frames as 'video' (AV1 MP4 files, lossy, as LeRobot "
                                  "records) or 'png' (lossless PNG frames in the data files)"),
    overwrite: bool = typer.Option(False, help="replace OUT if it exists"),
) -> None:
    """Export to LeRobot v3.0 (what LeRobot has no field for goes to OUT/meta/dq/; everything but
    video frames round-trips exactly)."""
    import os

    from dq_datasets.lerobot import DEFAULT_STATE_KEYS, export_lerobot

    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its configuration per file unless told errors only
    console = Console()
    r = export_lerobot(file, out, mask=mask, state_keys=state_key or DEFAULT_STATE_KEYS, task=task, fps=fps,
                       precision="float32" if float32 else "float64", images=not no_images, images_as=images_as,  # type: ignore[arg-type]
                       overwrite=overwrite)
    console.print(f"{r.episodes} episodes, {r.frames} frames -> {r.path} ({r.data_files} data file(s)) "
                  f"in {r.seconds:.2f} s ({r.frames_per_s:,.0f} frames/s)")
    console.print("features: " + ", ".join(r.features))
    if r.sidecar_columns:
        console.print("sidecar (meta/dq/): " + ", ".join(r.sidecar_columns))
    for note in r.notes:
        console.print(f"note: {note}")
