"""Success-only keeping as a sink filter (the curation study, section 3.3: "only successful rollouts are
retained"), with the counts a collection report needs."""

from __future__ import annotations

from dq_datasets.schema import EpisodeRecord, EpisodeSink

__all__ = ["SuccessOnly"]


class SuccessOnly:
    """Pass only successful episodes on to ``sink``; count kept and dropped ones.

    ``sink`` may be ``None`` to only count. ``add_episode`` returns the stored name, or ``None``
    for a dropped episode.

    Example:
        >>> import numpy as np
        >>> from dq_datasets.schema import EpisodeRecord
        >>> f = SuccessOnly(None)
        >>> ep = lambda ok: EpisodeRecord(obs={}, actions=np.zeros((2, 7)), rewards=np.zeros(2),
        ...                               dones=np.zeros(2, int), successes=np.array([False, ok]))
        >>> [f.add_episode(ep(ok)) for ok in (True, False, True)] and (f.kept, f.dropped, f.success_rate)
        (2, 1, 0.6666666666666666)
    """

    def __init__(self, sink: EpisodeSink | None) -> None:
        self.sink = sink
        self.kept = 0
        self.dropped = 0
        self.kept_names: list[str | None] = []  # None where the inner sink dropped it too

    @property
    def attempts(self) -> int:
        return self.kept + self.dropped

    @property
    def success_rate(self) -> float:
        """Rollout success rate so far (NaN before the first episode)."""
        return self.kept / self.attempts if self.attempts else float("nan")

    def add_episode(self, episode: EpisodeRecord) -> str | None:
        if not episode.success:
            self.dropped += 1
            return None
        name = self.sink.add_episode(episode) if self.sink is not None else f"kept_{self.kept}"
        self.kept += 1
        self.kept_names.append(name)
        return name

    def close(self) -> None:
        if self.sink is not None:
            self.sink.close()
