"""``dq``: the project's command line. ``dq --help`` lists the subcommands."""

from __future__ import annotations

import typer

from dq_cli import collect, demo

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="DQ: demonstration quality for robot-manipulation imitation learning.",
)


@app.callback()
def _root() -> None:
    """DQ: demonstration quality for robot-manipulation imitation learning."""


app.command("demo")(demo.demo)
app.command("collect")(collect.collect)


if __name__ == "__main__":
    app()
