"""Gate 4's image success classifier: a ResNet-18 (:mod:`dq_quality.resnet`, trained from scratch)
on the last camera frames of each episode (the quality-metrics article's ResNet classifiers).

``episode_features`` takes the episode's last ``frames`` frames of ``camera``
(:func:`~dq_quality.last_frames.last_frames`: stored ones, else its last states rendered at
``size``); ``predict_proba`` scores each frame and averages the frames' success probabilities
per episode (success is a property of the final state, and the last few frames all show it).
An episode without frames gets ``p = 0.5``, the most doubtful call, so it goes to review.

Training (:meth:`ImageSuccessClassifier.fit`) is seeded: each frame is one sample with its
episode's label, binary cross-entropy weighted for class balance (as the low-dim classifier's
``class_weight="balanced"``), AdamW, and random shifts of up to ``shift`` pixels (replicate
padding, then a random crop back to size: DrQ's and robomimic's ``CropRandomizer`` augmentation).
After the last epoch the BatchNorm statistics are recomputed over the training frames ("precise
BN"), since evaluation uses them and a short training leaves its running averages behind.

Saved as safetensors (weights and BatchNorm statistics) with the JSON metadata in the header
(format ``dq-success-classifier-image``, version 1, and a ``dq`` document: camera, size, frames,
width, training settings, held-out report); loading parses the header as JSON before any tensor
is read and never unpickles.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import TaskDescriptor
from dq_errors import InvalidArgument
from dq_quality.classifier_file import ClassifierFileError, ClassifierReport
from dq_quality.last_frames import last_frames

__all__ = ["IMAGE_FORMAT", "IMAGE_FORMAT_VERSION", "ImageOptions", "ImageSuccessClassifier", "image_features"]

IMAGE_FORMAT = "dq-success-classifier-image"
IMAGE_FORMAT_VERSION = "1"


@dataclass(frozen=True)
class ImageOptions:
    """What the classifier sees and how it is trained.

    ``frames``: how many of the episode's last frames (each scored, the scores averaged). Two by
    default: whether the nut is seated shows in the final frame, a second one a step earlier
    shows the same end state from a slightly different arm pose (twice the training images,
    and one odd frame does not decide alone), while more frames of a scene that has stopped
    moving repeat the same picture and cost one render and one training pass each;
    ``size``: the network's input side (frames of another size are resized; rendered frames are
    rendered at it); ``width``: channels of the ResNet's first stage (torchvision's 64);
    ``epochs``, ``batch_size``, ``lr``, ``weight_decay``: AdamW training; ``shift``: random-shift
    augmentation in pixels (0: none).
    """

    camera: str = "agentview"
    size: int = 84
    frames: int = 2
    width: int = 16
    epochs: int = 20
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    shift: int = 4

    def __post_init__(self) -> None:
        for k in ("size", "frames", "width", "epochs", "batch_size"):
            if int(getattr(self, k)) < 1:
                raise InvalidArgument(f"image classifier {k} must be a positive integer, got {getattr(self, k)!r}")
        if self.shift < 0 or not self.lr > 0 or self.weight_decay < 0:
            raise InvalidArgument(f"image classifier: shift >= 0, lr > 0 and weight_decay >= 0 needed, got "
                                  f"{self.shift}, {self.lr}, {self.weight_decay}")
        if not self.camera:
            raise InvalidArgument("image classifier: name a camera")


def image_features(ep: EpisodeRecord, task: TaskDescriptor | None, options: ImageOptions) -> dict[str, object]:
    """The image classifier's features of one episode: ``{"frames": its last frames or None}``."""
    return {"frames": last_frames(ep, task, options.camera, options.size, options.frames)}


def _batch(frames: np.ndarray, size: int):
    """uint8 ``(N, H, W, 3)`` -> float ``(N, 3, size, size)`` in [-0.5, 0.5]."""
    import torch
    import torch.nn.functional as F

    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255.0).sub_(0.5)
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return x


def _shift(x, pad: int, gen):
    """Random shifts of up to ``pad`` pixels per sample (replicate padding, random crop)."""
    import torch
    import torch.nn.functional as F

    n, _, h, w = x.shape
    padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    ox = torch.randint(0, 2 * pad + 1, (n,), generator=gen)
    oy = torch.randint(0, 2 * pad + 1, (n,), generator=gen)
    rows = (oy[:, None] + torch.arange(h)[None, :])[:, None, :, None].expand(n, x.shape[1], h, w + 2 * pad)
    cropped = padded.gather(2, rows)
    cols = (ox[:, None] + torch.arange(w)[None, :])[:, None, None, :].expand(n, x.shape[1], h, w)
    return cropped.gather(3, cols)


def _precise_batchnorm(model, x, batch_size: int) -> None:
    """Set the BatchNorm statistics to the training frames' (a cumulative average over one pass
    in training mode, no augmentation, weights unchanged): the running averages of a short
    training are still far from them, and evaluation uses them."""
    import torch

    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
    model.train()
    with torch.no_grad():
        for i in range(0, len(x), batch_size):
            model(x[i:i + batch_size])
    for m in bns:
        m.momentum = 0.1
    model.eval()


class ImageSuccessClassifier:
    """ResNet-18 on the last camera frames; see the module docstring."""

    name = "image-resnet18"

    def __init__(self, model: Any, options: ImageOptions, report: ClassifierReport | None = None,
                 seed: int = 0, losses: Sequence[float] = ()) -> None:
        self.model, self.options, self.report, self.seed = model, options, report, seed
        self.losses = [float(v) for v in losses]
        self.model.eval()

    # -- the protocol -------------------------------------------------------------------------
    def episode_features(self, ep: EpisodeRecord, task: TaskDescriptor | None = None) -> dict[str, object]:
        return image_features(ep, task, self.options)

    def frame_logits(self, frames: np.ndarray) -> np.ndarray:
        """The network's success logit of each frame of uint8 ``(N, H, W, 3)``."""
        import torch

        out = []
        self.model.eval()
        with torch.no_grad():
            for i in range(0, len(frames), 64):
                out.append(self.model(_batch(frames[i:i + 64], self.options.size)).numpy())
        return np.concatenate(out) if out else np.zeros(0, dtype=np.float32)

    def predict_proba(self, features: Sequence[Mapping[str, object]]) -> np.ndarray:
        p = np.full(len(features), 0.5)
        have = [(i, f["frames"]) for i, f in enumerate(features) if f.get("frames") is not None]
        if not have:
            return p
        stack = np.concatenate([np.asarray(fr) for _, fr in have])
        probs = 1.0 / (1.0 + np.exp(-self.frame_logits(stack).astype(np.float64)))
        start = 0
        for i, fr in have:
            n = len(np.asarray(fr))
            p[i] = float(probs[start:start + n].mean()) if n else 0.5
            start += n
        return p

    # -- training -----------------------------------------------------------------------------
    @classmethod
    def fit(cls, features: Sequence[Mapping[str, object]], labels: Sequence[float] | np.ndarray,
            options: ImageOptions | None = None, seed: int = 0) -> ImageSuccessClassifier:
        """Train a fresh network on the frames of ``features`` (episodes without frames are left out)."""
        import torch

        from dq_quality.resnet import ResNet18

        o = options or ImageOptions()
        y = np.asarray(labels, dtype=float)
        if len(features) != y.size:
            raise InvalidArgument(f"{len(features)} feature rows but {y.size} labels")
        frames, frame_y = [], []
        for f, lab in zip(features, y):
            fr = f.get("frames")
            if fr is not None and len(np.asarray(fr)) and lab in (0.0, 1.0):
                frames.append(np.asarray(fr))
                frame_y.append(np.full(len(np.asarray(fr)), lab))
        if not frames:
            raise InvalidArgument("no episode with camera frames to train the image classifier on")
        yy = np.concatenate(frame_y)
        n_pos, n_neg = int((yy == 1).sum()), int((yy == 0).sum())
        if not n_pos or not n_neg:
            raise InvalidArgument(f"a success classifier needs successes and failures; got {n_pos} success and "
                                  f"{n_neg} failure frames (collect failures with --keep-failures)")
        x_all = _batch(np.concatenate(frames), o.size)  # resized once; shifts are drawn per batch
        t_all = torch.from_numpy(yy).float()
        torch.manual_seed(seed)
        gen = torch.Generator().manual_seed(seed)
        model = ResNet18(o.width)
        opt = torch.optim.AdamW(model.parameters(), lr=o.lr, weight_decay=o.weight_decay)
        loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor(n_neg / n_pos))
        losses = []
        model.train()
        for _ in range(o.epochs):
            order = torch.randperm(len(t_all), generator=gen)
            total = 0.0
            for i in range(0, len(order), o.batch_size):
                idx = order[i:i + o.batch_size]
                if len(idx) < 2:  # BatchNorm needs two samples
                    continue
                xb = x_all[idx]
                if o.shift:
                    xb = _shift(xb, o.shift, gen)
                loss = loss_fn(model(xb), t_all[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            losses.append(total / len(t_all))
        _precise_batchnorm(model, x_all, o.batch_size)
        return cls(model, o, seed=seed, losses=losses)

    # -- persistence --------------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        import torch

        return {"name": self.name, "options": asdict(self.options), "seed": self.seed, "losses": self.losses,
                "report": self.report.as_dict() if self.report else None, "torch_version": torch.__version__}

    def save(self, path: str | Path) -> Path:
        from dq_policies.checkpoint import save_tensors

        p = Path(path)
        save_tensors(p, self.model.state_dict(), {"format": IMAGE_FORMAT, "format_version": IMAGE_FORMAT_VERSION,
                                                  "dq": json.dumps(self.metadata())})
        return p

    @classmethod
    def load(cls, path: str | Path) -> ImageSuccessClassifier:
        """Read a saved image classifier; :class:`~dq_quality.classifier.ClassifierFileError` naming
        the file for a truncated, foreign or inconsistent one."""
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        from dq_policies.checkpoint import CheckpointError, read_header
        from dq_quality.resnet import ResNet18

        p = Path(path)
        try:
            meta = read_header(p).get("__metadata__") or {}
        except CheckpointError as exc:
            raise ClassifierFileError(p, str(exc).removeprefix(f"{p}: ")) from None
        if meta.get("format") != IMAGE_FORMAT:
            raise ClassifierFileError(p, f"format {meta.get('format')!r}, expected {IMAGE_FORMAT!r}")
        if meta.get("format_version") != IMAGE_FORMAT_VERSION:
            raise ClassifierFileError(p, f"format_version {meta.get('format_version')!r} is not supported "
                                         f"(this DQ reads {IMAGE_FORMAT_VERSION!r})")
        try:
            doc = json.loads(meta["dq"])
            options = ImageOptions(**doc["options"])
            report = ClassifierReport(**doc["report"]) if doc.get("report") else None
            model = ResNet18(options.width)
            model.load_state_dict(load_file(str(p)), strict=True)
        except (KeyError, TypeError, ValueError, RuntimeError, SafetensorError, InvalidArgument) as exc:
            raise ClassifierFileError(p, f"{type(exc).__name__}: {str(exc)[:300]}") from None
        return cls(model, options, report, int(doc.get("seed", 0)), doc.get("losses", ()))
