"""``dq report FILE --out DIR``: report.json + a self-contained report.html (:mod:`dq_report`).

Exit codes fit CI: 0 when the rejected share is at most ``--max-rejected``, 1 above it; a refused
operation is one stderr line and exit 1, unreadable input exit 2 (:mod:`dq_cli.errors`). The dataset
is only read.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from dq_cli.quality import (
    CALIBRATION_HELP,
    MARKS_HELP,
    PRESET_HELP,
    ROBOT_HELP,
    SIM_HELP,
    _count,
    progress_bar,
    resolve_marks,
    resolve_thresholds,
)


def make_report(file: Path, out: Path, *, preset: str = "bc", thresholds: Path | None = None,
                calibrate_on: Path | None = None, quantile: float = 0.99, mask: str | None = None,
                dtw: bool = False, classifier: Path | None = None, sim: bool = False, marks: str = "auto",
                robot: Path | None = None, calibration: Path | None = None):
    """Marks, thresholds and classifier first (bad ones refused before reading the episodes), then the report;
    the dataset is opened once for all of it (:func:`~dq_datasets.holding.holding`)."""
    from dq_datasets.holding import holding
    from dq_quality.classifier import LowDimSuccessClassifier
    from dq_report import ReportOptions, build_report, write_report

    with holding(file):
        m = resolve_marks(file, sim, marks)
        t = resolve_thresholds(preset, thresholds, calibrate_on, quantile, m)
        clf = LowDimSuccessClassifier.load(classifier) if classifier else None
        err = Console(stderr=True)
        with progress_bar(_count(file, mask), "quality gates") as tick:
            rep = build_report(file, ReportOptions(t, mask=mask, dtw=dtw, classifier=clf, marks=m, robot=robot,
                                                    calibration=calibration), out, progress=tick,
                               step=lambda s: err.print(f"[dim]{s}...[/]"))
    return rep, write_report(rep, out)


def report(file: Path = typer.Argument(..., help="robomimic HDF5 file, LeRobot folder (or repo id user/name in "
                                      "LeRobot's cache) or ACT folder (read only)"),
           out: Path = typer.Option(..., help="output folder for report.json and report.html"),
           mask: str = typer.Option(None, help="only the demos of this filter key"),
           preset: str = typer.Option("bc", help=PRESET_HELP),
           sim: bool = typer.Option(False, help=SIM_HELP),
           marks: str = typer.Option("auto", help=MARKS_HELP),
           thresholds: Path = typer.Option(None, help="TOML overriding preset keys"),
           calibrate_on: Path = typer.Option(None, help="reference set of good demos: sim-scale thresholds"),
           quantile: float = typer.Option(0.99, help="reference quantile the quality-metrics article's 'good demo' mark maps onto"),
           dtw: bool = typer.Option(False, help="also the DTW matrix and per-operator DTW consistency (slower)"),
           classifier: Path = typer.Option(None, help="success classifier for unlabelled demos"),
           robot: Path = typer.Option(None, exists=True, dir_okay=False, help=ROBOT_HELP),
           calibration: Path = typer.Option(None, exists=True, dir_okay=False, help=CALIBRATION_HELP),
           max_rejected: float = typer.Option(0.25, help="exit 1 when a larger share is rejected")) -> None:
    """Gate funnel, the robot (from its embodiment: arms, joints, units, rate, assumptions), per-joint
    plots per arm, per-arm metrics, per-operator table, coverage and diversity figures, what could not
    be computed and why, advice, and the review queue (with clips where the set has camera frames)."""
    from dq_datasets.locate import resolve_dataset

    reference = resolve_dataset(calibrate_on) if calibrate_on is not None else None
    rep, (j, h) = make_report(resolve_dataset(file), out, preset=preset, thresholds=thresholds, calibrate_on=reference,
                              quantile=quantile, mask=mask, dtw=dtw, classifier=classifier, sim=sim, marks=marks,
                              robot=robot, calibration=calibration)
    c = rep.data["counts"]
    mk = rep.data.get("marks") or {}
    typer.echo(f"accepted {c['accepted']}, review {c['review']}, rejected {c['rejected']} "
               f"({rep.data['rejected_fraction']:.1%}; {rep.data['thresholds']['source']}; "
               f"marks {mk.get('scale')}: {mk.get('why')})")
    typer.echo(f"report: {h}\njson: {j}")
    if rep.data["rejected_fraction"] > max_rejected:
        raise typer.Exit(1)
