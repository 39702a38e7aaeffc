"""``dq``: the project's command line. ``dq --help`` lists the subcommands."""

from __future__ import annotations

import typer

from dq_cli import collect, demo, inspect_, quality, render, report, rollouts, study
from dq_cli import train as train_cmd
from dq_cli.errors import DQGroup
from dq_cli.export import export_app
from dq_cli.import_ import import_app

# DQGroup maps every DQError of every subcommand to one stderr line and an exit code (errors.py).
app = typer.Typer(
    cls=DQGroup,
    add_completion=False,
    no_args_is_help=True,
    help="DQ: demonstration quality for robot-manipulation imitation learning.",
)


@app.callback()
def _root() -> None:
    """DQ: demonstration quality for robot-manipulation imitation learning."""


app.command("demo")(demo.demo)
app.command("rollout")(demo.rollout)
app.command("collect")(collect.collect)
app.command("evaluate")(rollouts.evaluate)
app.command("augment")(rollouts.augment)
app.command("render")(render.render)
app.command("info")(inspect_.info)
app.command("metrics")(inspect_.metrics)
app.command("filter")(inspect_.filter_)
app.command("episodes")(inspect_.episodes)
app.command("study")(study.study)
app.command("train")(train_cmd.train)
app.add_typer(export_app, name="export")
app.add_typer(import_app, name="import")
app.add_typer(quality.quality_app, name="quality")
app.command("review")(quality.review)
app.command("report")(report.report)


if __name__ == "__main__":
    app()
