"""What every success classifier file shares: the error naming a file that cannot be used, and the
held-out validation report a trained classifier carries (:mod:`dq_quality.classifier` for the
low-dimensional kind and the loader, :mod:`dq_quality.image_classifier` for the image kind)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from dq_errors import UnreadableInput

__all__ = ["ClassifierFileError", "ClassifierReport"]


class ClassifierFileError(UnreadableInput):
    """A classifier file cannot be used: unreadable, of another format, or inconsistent (names the file)."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = str(path)
        super().__init__(f"{path}: not a usable success classifier ({problem})")


@dataclass(frozen=True)
class ClassifierReport:
    """Held-out validation of a classifier (the quality-metrics article: always validate on a fresh labelled set)."""

    n_train: int
    n_test: int
    accuracy: float
    precision: float
    recall: float
    confusion: list[list[int]]  # [[tn, fp], [fn, tp]]
    doubtful: int  # held-out calls within the margin of 0.5

    def as_dict(self) -> dict[str, object]:
        return asdict(self)
