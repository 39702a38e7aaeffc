"""The image and the low-dim success classifiers trained and validated on the same episodes, with
the held-out failures sorted into kinds by how hard they are.

A failure's kind comes from its final low-dimensional state and the file's task descriptor (the
nut's columns of ``obs["object"]``, the peg's position ``target_xy``), with the thresholds of
the 0-4 rubric (:mod:`dq_envs.stages`):

* ``on_peg``: the nut ends within 3 cm of the peg in x and y (the rubric's stage 3) but not
  seated (the near miss that looks most like a success);
* ``beside_peg``: it was lifted, then ends low (centre below :data:`LOW_Z`: on the table, or
  leaning on the peg's base) within :data:`BESIDE` of the peg (a drop near the goal);
* ``never_lifted``: the nut was never lifted (rubric stage below 2: a fumbled grasp, or an attempt
  cut off by the horizon before it got the nut), the easy kind;
* ``other``: lifted, and dropped elsewhere or still held at the end; ``unknown`` where the task
  has no fixed target or the nut's columns are unknown.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import TaskDescriptor, UnknownTaskError
from dq_quality.classifier import (
    ClassifierReport,
    LowDimSuccessClassifier,
    SuccessClassifier,
    evaluate,
    holdout_split,
    lowdim_features,
)
from dq_quality.image_classifier import ImageOptions, ImageSuccessClassifier, image_features

__all__ = ["BESIDE", "CATEGORIES", "LOW_Z", "Comparison", "LabelledEpisode", "compare", "failure_kind", "labelled_episodes", "strata"]

BESIDE = 0.10  # m: a nut on the table this close to the peg (xy) was "dropped beside the peg"
LOW_Z = 0.90  # m: nut centre below this and not around the peg: it lies on the table (0.83 flat) or leans
CATEGORIES = ("success", "on_peg", "beside_peg", "other", "never_lifted", "unknown")
_SETTLE = 20  # steps: the nut spawns above the table and falls during the first steps


def failure_kind(ep: EpisodeRecord, task: TaskDescriptor | None) -> str:
    """The kind of failure ``ep`` would be (see the module docstring), from its final state."""
    from dq_envs.stages import SQUARE_LIFTED_Z, SQUARE_OVER_PEG_XY

    if task is None or task.target_xy is None:
        return "unknown"
    try:
        cols = task.object_slice("object_pos")
    except UnknownTaskError:
        return "unknown"
    obj = np.asarray((ep.obs or {}).get("object", np.zeros((0, 0))), dtype=np.float64)
    if obj.ndim != 2 or obj.shape[1] < cols.stop or not len(obj) or not np.isfinite(obj).all():
        return "unknown"
    nut = obj[:, cols]
    d = nut[-1, :2] - np.asarray(task.target_xy)
    if np.all(np.abs(d) < SQUARE_OVER_PEG_XY):
        return "on_peg"
    if ep.task_stages is not None and len(ep.task_stages):
        lifted = int(np.max(ep.task_stages)) >= 2
    else:
        lifted = bool(len(nut) > _SETTLE and nut[_SETTLE:, 2].max() > SQUARE_LIFTED_Z)
    if not lifted:
        return "never_lifted"
    if nut[-1, 2] < LOW_Z and float(np.linalg.norm(d)) < BESIDE:
        return "beside_peg"
    return "other"


@dataclass
class LabelledEpisode:
    """One labelled episode with what both classifiers need and its kind."""

    file: str
    demo: str
    label: float
    kind: str  # "success" or the failure kind
    lowdim: dict[str, object]
    image: dict[str, object]


def labelled_episodes(files: Sequence[str | Path], options: ImageOptions,
                      progress: Any = None) -> list[LabelledEpisode]:
    """Every labelled episode of ``files`` (the simulator's label, 0 for filter key ``failed``),
    read once each: low-dim features, the image classifier's frames and the failure kind."""
    from dq_quality.pipeline import scan
    from dq_quality.presets import load_preset

    def features(ep: EpisodeRecord, task: TaskDescriptor | None) -> dict[str, Any]:
        return {"lowdim": lowdim_features(ep, task), "image": image_features(ep, task, options),
                "kind": failure_kind(ep, task)}

    out = []
    for f in files:
        s = scan(f, load_preset("bc"), features=features, progress=progress)
        for d in s.table.index:
            label = 0.0 if d in s.failed else float(s.table.at[d, "success"])
            if not np.isfinite(label):
                continue
            feats = s.side[d]["features"]
            out.append(LabelledEpisode(str(f), str(d), label, "success" if label == 1 else feats["kind"],
                                       feats["lowdim"], feats["image"]))
    return out


@dataclass
class Comparison:
    """Both classifiers' held-out reports on the same episodes, and accuracy per kind."""

    image: ClassifierReport
    lowdim: ClassifierReport
    by_kind: dict[str, dict[str, float]]  # kind -> {"n", "image", "lowdim"} (accuracy on that kind)
    test: list[str] = field(default_factory=list)  # the held-out episodes, "file:demo"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _kind_accuracy(clf: SuccessClassifier, eps: list[LabelledEpisode], attr: str) -> dict[str, tuple[int, float]]:
    p = clf.predict_proba([getattr(e, attr) for e in eps])
    right = (p >= 0.5).astype(float) == np.array([e.label for e in eps])
    out = {}
    for kind in CATEGORIES:
        sel = np.array([e.kind == kind for e in eps])
        if sel.any():
            out[kind] = (int(sel.sum()), float(right[sel].mean()))
    return out


def strata(episodes: Sequence[LabelledEpisode]) -> np.ndarray:
    """The split's strata: each episode's kind, so every kind with two or more episodes lands on
    both sides (rare hard failures too); a kind with one episode joins the most common failure
    kind (and where that leaves a stratum of one, the strata are the labels)."""
    count = Counter(e.kind for e in episodes)
    common = [k for k, n in count.most_common() if k != "success" and n >= 2]
    out = np.array([e.kind if e.kind == "success" or count[e.kind] >= 2 else (common[0] if common else e.kind)
                    for e in episodes])
    if min(Counter(out.tolist()).values()) < 2:  # no failure kind to join: by label only
        out = np.array(["success" if e.label == 1 else "failure" for e in episodes])
    return out


def compare(episodes: list[LabelledEpisode], options: ImageOptions, *, holdout: float = 0.3, seed: int = 0,
            margin: float = 0.2) -> tuple[ImageSuccessClassifier, LowDimSuccessClassifier, Comparison]:
    """Split ``episodes`` once (stratified by kind, :func:`strata`; seeded), fit both classifiers on the training
    part, validate both on the held-out part; each classifier carries its own report."""
    y = np.array([e.label for e in episodes])
    tr, te = holdout_split(strata(episodes), holdout, seed)
    train, test = [episodes[i] for i in tr], [episodes[i] for i in te]
    img = ImageSuccessClassifier.fit([e.image for e in train], y[tr], options, seed=seed)
    low = LowDimSuccessClassifier.fit([e.lowdim for e in train], y[tr], seed=seed)
    img.report = evaluate(img, [e.image for e in test], y[te], margin, len(tr))
    low.report = evaluate(low, [e.lowdim for e in test], y[te], margin, len(tr))
    ki, kl = _kind_accuracy(img, test, "image"), _kind_accuracy(low, test, "lowdim")
    by_kind = {k: {"n": ki[k][0], "image": ki[k][1], "lowdim": kl[k][1]} for k in ki}
    return img, low, Comparison(img.report, low.report, by_kind, [f"{Path(e.file).name}:{e.demo}" for e in test])
