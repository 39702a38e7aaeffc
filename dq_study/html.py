"""The study's ``index.html``: tables and matplotlib figures embedded as base64 PNG.

Self-contained on purpose (one file, no network, no template engine): a page is a list of
sections, each a heading, an optional note, a table (pandas ``to_html``) and/or figures. The
skeleton, escaping, embedded figures and the atomic write are :mod:`dq_pages`, shared with the
dataset report (``dq_report``).
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dq_pages import document, escape, img, write_html
from dq_pages import figure_png as figure_bytes

__all__ = ["Section", "figure_png", "page", "study_figures", "write_page"]

_STYLE = """body{margin:2em;max-width:1200px}
table{margin:.5em 0 1.5em}td,th{padding:2px 6px;text-align:right}img{margin:.5em 0}.note{color:#555}"""


@dataclass
class Section:
    title: str
    note: str = ""
    table: pd.DataFrame | None = None
    figures: list[str] = field(default_factory=list)  # base64 PNGs


def figure_png(fig: Any) -> str:
    """A matplotlib figure as base64 PNG (the figure is closed)."""
    fig.tight_layout()
    return base64.b64encode(figure_bytes(fig)).decode()


def page(title: str, sections: list[Section], intro: str = "") -> str:
    parts = [f"<h1>{escape(title)}</h1>"]
    if intro:
        parts.append(f"<p class='note'>{escape(intro)}</p>")
    for s in sections:
        parts.append(f"<h2>{escape(s.title)}</h2>")
        if s.note:
            parts.append(f"<p class='note'>{escape(s.note)}</p>")
        if s.table is not None and len(s.table):
            parts.append(s.table.to_html(index=False, float_format=lambda v: f"{v:.3f}", na_rep="-", escape=True))
        parts.extend(img(b, s.title) for b in s.figures)
    return document(title, "\n".join(parts), _STYLE)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def success_figure(success: pd.DataFrame) -> str | None:
    """Table 2 as grouped bars with +- std error bars."""
    if success.empty or bool(np.isnan(np.asarray(success["success_mean"], dtype=float)).all()):
        return None
    plt = _plt()
    archs = list(dict.fromkeys(success["architecture"]))
    conds = list(dict.fromkeys(success["label"]))
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(conds) * len(archs)), 3.8))
    width = 0.8 / len(archs)
    for i, arch in enumerate(archs):
        part = success[success["architecture"] == arch].set_index("label").reindex(conds)
        ax.bar(np.arange(len(conds)) + i * width, part["success_mean"], width, yerr=part["success_std"],
               capsize=3, label=arch)
    ax.set_xticks(np.arange(len(conds)) + width * (len(archs) - 1) / 2, conds, rotation=30, ha="right")
    ax.set(ylabel="success rate", ylim=(0, 1), title="success (mean +- std over training seeds)")
    ax.legend()
    return figure_png(fig)


def scatter_figures(success: pd.DataFrame, conds: pd.DataFrame, corr: pd.DataFrame) -> list[str]:
    """Figures 1, 2 and 4: success vs each correlate, one panel per architecture."""
    if success.empty:
        return []
    plt = _plt()
    merged = success.merge(conds, on=["condition"], how="left", suffixes=("", "_c"))
    archs = list(dict.fromkeys(merged["architecture"]))
    out = []
    for x in ("tier_entropy", "total_timesteps", "d_pair"):
        fig, axes = plt.subplots(1, len(archs), figsize=(4.2 * len(archs), 3.4), squeeze=False)
        for ax, arch in zip(axes[0], archs):
            part = merged[merged["architecture"] == arch]
            ax.errorbar(part[x], part["success_mean"], yerr=part["success_std"], fmt="o", capsize=3)
            for _, row in part.iterrows():
                ax.annotate(str(row["label"]), (row[x], row["success_mean"]), fontsize=7, alpha=0.8)
            c = corr.loc[(corr["architecture"] == arch) & (corr["group"] == "all") & (corr["x"] == x)]
            r, p = (np.asarray(c["r"], dtype=float), np.asarray(c["p"], dtype=float))
            stat = f"r = {r[0]:.2f}, p = {p[0]:.2f}" if len(r) and np.isfinite(r[0]) else "r: n/a"
            ax.set(xlabel=x, ylabel="success rate", title=f"{arch}: {stat}")
        out.append(figure_png(fig))
    return out


def curve_figure(curves: pd.DataFrame) -> str | None:
    """Figure 3: valid (solid) and train (dashed) loss per epoch, mean over seeds, per architecture."""
    if curves.empty or bool(np.isnan(np.asarray(curves[["train_loss", "valid_loss"]], dtype=float)).all()):
        return None
    plt = _plt()
    archs = list(dict.fromkeys(curves["architecture"]))
    fig, axes = plt.subplots(1, len(archs), figsize=(5 * len(archs), 3.6), squeeze=False)
    for ax, arch in zip(axes[0], archs):
        part = curves[(curves["architecture"] == arch) & (curves["repeat"] == 0)]
        for i, (cond, sub) in enumerate(part.groupby("condition", sort=False)):
            mean = sub.groupby("epoch")[["train_loss", "valid_loss"]].mean()
            color = f"C{i % 10}"
            ax.plot(mean.index, mean["valid_loss"], color=color, label=f"{cond} valid")
            ax.plot(mean.index, mean["train_loss"], color=color, linestyle="--", alpha=0.6)
        ax.set(xlabel="epoch", ylabel="loss", title=f"{arch}: valid (solid), train (dashed)")
        ax.legend(fontsize=7)
    return figure_png(fig)


def variance_figure(variance: pd.DataFrame) -> str | None:
    if variance.empty or not variance["n"].sum():
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    for i, runs in enumerate(variance["runs"]):
        ax.scatter(list(runs), [i] * len(runs), s=30)
    ax.set_yticks(range(len(variance)), [s.split(" (")[0] for s in variance["source"]])
    ax.set(xlabel="success rate", xlim=(-0.02, 1.02), title="variance decomposition (sec. 5.3)")
    return figure_png(fig)


def write_page(path: Path, title: str, sections: list[Section], intro: str = "") -> Path:
    return write_html(path, page(title, sections, intro))


def study_figures(success: pd.DataFrame, conds: pd.DataFrame, corr: pd.DataFrame, curves: pd.DataFrame,
                  variance: pd.DataFrame) -> dict[str, list[str]]:
    """Every figure of the page, by section."""
    def some(x: str | None) -> list[str]:
        return [x] if x else []

    return {"success": some(success_figure(success)), "scatter": scatter_figures(success, conds, corr),
            "curves": some(curve_figure(curves)), "variance": some(variance_figure(variance))}
