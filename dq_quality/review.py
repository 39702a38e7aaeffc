"""The human review queue: list what the pipeline queued and record people's decisions.

Decisions live with the dataset as filter keys (``dq_review_accepted``, ``dq_review_rejected``;
in a robomimic file, or beside a LeRobot folder in ``<folder>.dq_filter_keys.json``: see
:mod:`dq_datasets.filter_keys`), so they travel with it and every later pipeline run respects
them; each decision is also appended to an audit log (JSON lines: who, when, what, why) beside
the dataset, ``<stem>.dq_review.jsonl``, which is only ever appended to. Where the dataset has
camera frames, ``dq review`` writes each queued episode's clip into ``<stem>.dq_review_media/``.
"""

from __future__ import annotations

import getpass
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal, TypedDict

from dq_datasets.filter_keys import add_filter_keys
from dq_datasets.protocol import open_reader
from dq_errors import InvalidArgument, NotFound, UnreadableInput

__all__ = [
    "ACCEPTED_KEY",
    "PASS_KEY",
    "QUEUE_KEY",
    "REJECTED_KEY",
    "Decision",
    "QueueItem",
    "audit_log_path",
    "decide",
    "decisions",
    "media_path",
    "queue",
    "read_audit_log",
    "results_path",
]

PASS_KEY = "dq_accepted"
QUEUE_KEY = "dq_review"
ACCEPTED_KEY = "dq_review_accepted"
REJECTED_KEY = "dq_review_rejected"


class QueueItem(TypedDict):
    """One queued demo: its name and the pipeline's findings that sent it to review."""

    demo: str
    reasons: list[dict[str, object]]


def audit_log_path(dataset: str | Path) -> Path:
    p = Path(dataset)
    return p.with_name(p.stem + ".dq_review.jsonl")


def media_path(dataset: str | Path) -> Path:
    """Where ``dq review`` writes the queued episodes' clips (:mod:`.clips`): ``<stem>.dq_review_media/``."""
    p = Path(dataset)
    return p.with_name(p.stem + ".dq_review_media")


def results_path(dataset: str | Path) -> Path:
    """Where the pipeline writes its per-episode results (gate findings, review reasons)."""
    p = Path(dataset)
    return p.with_name(p.stem + ".dq_quality.json")


@dataclass(frozen=True)
class Decision:
    demo: str
    decision: Literal["accept", "reject"]


def _keys(path: Path) -> dict[str, list[str]]:
    with open_reader(path) as r:
        have = set(r.filter_keys())
        return {k: r.mask(k) for k in (PASS_KEY, QUEUE_KEY, ACCEPTED_KEY, REJECTED_KEY) if k in have} | {
            "_demos": r.demos()}


def decisions(path: str | Path) -> dict[str, str]:
    """``{demo: "accept" | "reject"}`` recorded in the dataset's review filter keys."""
    keys = _keys(Path(path))
    out = {d: "accept" for d in keys.get(ACCEPTED_KEY, [])}
    out.update({d: "reject" for d in keys.get(REJECTED_KEY, [])})
    return out


def decide(path: str | Path, *, accept: Iterable[str] = (), reject: Iterable[str] = (), note: str = "",
           who: str | None = None) -> list[dict[str, str]]:
    """Record decisions: filter keys first (each written atomically), then the audit log lines.

    Also moves the decided demos out of ``dq_review`` and into / out of ``dq_accepted`` when the
    pipeline has written those keys. Unknown demos or a demo both accepted and rejected are
    refused before anything is written.
    """
    p = Path(path)
    acc, rej = list(dict.fromkeys(accept)), list(dict.fromkeys(reject))
    if not acc and not rej:
        raise InvalidArgument("nothing to record: pass --accept and/or --reject demo names")
    both = sorted(set(acc) & set(rej))
    if both:
        raise InvalidArgument(f"accepted and rejected at once: {both}")
    keys = _keys(p)
    unknown = [d for d in acc + rej if d not in set(keys["_demos"])]
    if unknown:
        raise NotFound(f"{p}: no such demo(s) {unknown}")
    accepted = [d for d in keys.get(ACCEPTED_KEY, []) if d not in rej] + [d for d in acc if d not in keys.get(ACCEPTED_KEY, [])]
    rejected = [d for d in keys.get(REJECTED_KEY, []) if d not in acc] + [d for d in rej if d not in keys.get(REJECTED_KEY, [])]
    updates = {ACCEPTED_KEY: accepted, REJECTED_KEY: rejected}
    if QUEUE_KEY in keys:
        updates[QUEUE_KEY] = [d for d in keys[QUEUE_KEY] if d not in set(acc + rej)]
    if PASS_KEY in keys:
        order = {d: i for i, d in enumerate(keys["_demos"])}
        passed = (set(keys[PASS_KEY]) | set(acc)) - set(rej)
        updates[PASS_KEY] = sorted(passed, key=order.__getitem__)
    add_filter_keys(p, updates, overwrite=True)  # one atomic step: the keys never disagree
    user = who or os.environ.get("DQ_REVIEWER") or getpass.getuser()
    when = datetime.now(UTC).isoformat(timespec="seconds")
    entries = [{"time": when, "who": user, "demo": d, "decision": kind, "note": note, "dataset": p.name}
               for kind, names in (("accept", acc), ("reject", rej)) for d in names]
    log = audit_log_path(p)
    with open(log, "a", encoding="utf-8") as f:  # append-only: whole lines, flushed to disk
        f.write("".join(json.dumps(e) + "\n" for e in entries))
        f.flush()
        os.fsync(f.fileno())
    return entries


def read_audit_log(path: str | Path) -> list[dict[str, str]]:
    """Every entry of the dataset's audit log, oldest first (empty when there is none)."""
    log = audit_log_path(path)
    if not log.exists():
        return []
    out = []
    for i, line in enumerate(log.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except ValueError:
                raise UnreadableInput(f"{log}, line {i}: not JSON") from None
    return out


def queue(path: str | Path) -> list[QueueItem]:
    """The queued demos (filter key ``dq_review``) with the pipeline's reasons for each."""
    p = Path(path)
    keys = _keys(p)
    if QUEUE_KEY not in keys:
        raise NotFound(f"{p}: no review queue yet (filter key {QUEUE_KEY!r}); run `dq quality run {p}` first")
    reasons: dict[str, list[dict[str, object]]] = {}
    res = results_path(p)
    if res.exists():
        try:
            data = json.loads(res.read_text())
        except ValueError:
            raise UnreadableInput(f"{res}: not JSON") from None
        reasons = {e["demo"]: e["findings"] for e in data.get("episodes", [])}
    return [{"demo": d, "reasons": [f for f in reasons.get(d, []) if f.get("action") == "review"] or reasons.get(d, [])}
            for d in keys[QUEUE_KEY]]
