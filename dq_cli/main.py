"""``dq``: the project's command line. ``dq --help`` lists the subcommands."""

from __future__ import annotations

import typer

from dq_cli import collect, demo, inspect_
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
app.command("info")(inspect_.info)
app.command("metrics")(inspect_.metrics)
app.command("filter")(inspect_.filter_)
app.add_typer(export_app, name="export")
app.add_typer(import_app, name="import")


if __name__ == "__main__":
    app()
