"""Noisy-rollout augmentation (the curation study, sections 3.3, 5.4-5.5): roll policies out with Gaussian
noise on the executed action (every non-gripper column, gripper untouched), record the clean action as the label,
keep successful rollouts until the requested number is kept, split evenly across the policies.

One engine stream per (sigma, policy), in that order: attempt ``i`` of policy ``p`` at ``sigma``
resets the env with ``derive_seed(seed, 0xA06, p, round(sigma * 1e6), i)`` (the policy seed
likewise, another stream), so the file is the same for any worker count or backend, and a rerun
of the same command continues an interrupted file. Episodes end at the first success or the
horizon.

Stored per demo: ``policy_id`` (the spec), ``policy_file`` / ``policy_sha256`` (checkpoint
identity, for file specs), ``sigma``, ``reset_seed``, ``policy_seed``, ``augment_seed``,
``attempt``, ``augment_fingerprint``. Per file: ``/data@dq_augmentation`` (JSON: per policy and
sigma the kept / attempted counts, i.e. the rollout success rate, and the filter-key names).
Filter keys: ``policy_<k>`` (k from 1, in ``--policy`` order), ``sigma_<s>``, and
``policy_<k>_sigma_<s>`` in a sweep.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dq_errors import InvalidArgument
from dq_rollouts.jobs import (
    EnvSpec,
    EpisodeJob,
    EpisodeResult,
    check_positive,
    check_sigma,
    derive_seed,
)
from dq_rollouts.settings import RunSettings

__all__ = ["AugmentOptions", "AugmentPart", "AugmentSummary", "augment", "parse_sigmas", "sigma_key"]

_RESET_STREAM = 0xA06
_POLICY_STREAM = 0xA07


def parse_sigmas(text: str | float | tuple[float, ...]) -> tuple[float, ...]:
    """``"0.02,0.05"`` -> ``(0.02, 0.05)``; each checked finite and >= 0, no duplicates."""
    items = text.split(",") if isinstance(text, str) else (list(text) if isinstance(text, tuple) else [text])
    if not items or any(isinstance(s, str) and not s.strip() for s in items):
        raise InvalidArgument(f"sigma {text!r}: give one number or a comma-separated list (0.02,0.05)")
    values = tuple(check_sigma(s.strip() if isinstance(s, str) else s) for s in items)
    if len(set(values)) != len(values):
        raise InvalidArgument(f"sigma {text!r}: a value is repeated")
    return values


def sigma_key(sigma: float) -> str:
    return f"sigma_{sigma:g}"


@dataclass(frozen=True, kw_only=True)
class AugmentOptions(RunSettings):
    """The :class:`~dq_rollouts.settings.RunSettings` (seed, workers, ray, env_id, horizon) and
    ``episodes`` successful rollouts per sigma, split evenly across ``policies`` (the first
    ``episodes % len(policies)`` policies get one more); a policy stops after
    ``max_attempts_factor`` attempts per episode it owes."""

    policies: tuple[str, ...]
    sigmas: tuple[float, ...] = (0.05,)
    episodes: int = 300
    max_attempts_factor: int = 20

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.policies:
            raise InvalidArgument("give at least one policy (--policy SPEC)")
        if len(set(self.policies)) != len(self.policies):
            raise InvalidArgument(f"a policy is repeated in {list(self.policies)}")
        parse_sigmas(tuple(self.sigmas))
        if int(self.episodes) != self.episodes or self.episodes < len(self.policies):
            raise InvalidArgument(f"episodes must be an integer >= the number of policies ({len(self.policies)}), "
                                  f"got {self.episodes!r}")
        check_positive("max_attempts_factor", self.max_attempts_factor)

    def shares(self) -> list[int]:
        n, k = int(self.episodes), len(self.policies)
        return [n // k + (1 if i < n % k else 0) for i in range(k)]


@dataclass
class AugmentPart:
    policy: str
    sigma: float
    key: str
    target: int
    kept: int = 0
    attempts: int = 0

    @property
    def success_rate(self) -> float:
        return self.kept / self.attempts if self.attempts else float("nan")


@dataclass
class AugmentSummary:
    path: str
    parts: list[AugmentPart] = field(default_factory=list)
    resumed: int = 0
    wall_s: float = 0.0
    sim_steps: int = 0

    @property
    def kept(self) -> int:
        return sum(p.kept for p in self.parts)

    @property
    def attempts(self) -> int:
        return sum(p.attempts for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        return {"parts": [{**vars(p), "success_rate": p.success_rate} for p in self.parts],
                "kept": self.kept, "attempts": self.attempts}


def _identities(specs: tuple[str, ...]) -> list[dict[str, Any]]:
    from dq_policies.registry import check_spec, policy_identity

    for spec in specs:
        check_spec(spec)
    return [policy_identity(s) for s in specs]


def _env_for(policies: list[Any], opts: AugmentOptions) -> EnvSpec:
    from dq_rollouts.evaluate import policy_env

    found = {json.dumps(policy_env(p), sort_keys=True, default=str) for p in policies}
    if len(found) > 1:
        raise InvalidArgument(f"the policies were made for different envs/horizons ({sorted(found)}); augment one env at a time")
    return opts.env_for(*policy_env(policies[0]))


def _fingerprint(ids: list[dict[str, Any]], env: EnvSpec, seed: int) -> str:
    body = json.dumps({"policies": [(i["spec"], i["sha256"]) for i in ids], "env": [env.env_id, env.horizon,
                       env.env_kwargs_json], "seed": seed, "version": 1}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


def _resume(path: Path, fingerprint: str, parts: dict[tuple[int, float], AugmentPart]) -> None:
    """Count kept demos and attempts per (policy, sigma) in an existing file; refuse other recipes."""
    from dq_datasets.protocol import open_reader

    if not path.exists():
        return
    with open_reader(path) as r:
        for demo in r.demos():
            m = r.metadata(demo)
            if m.get("augment_fingerprint") != fingerprint:
                raise InvalidArgument(f"{path}: demo {demo} was not written by this augmentation (other policies, "
                                      "checkpoint contents, env or seed); use another --out")
            key = (int(m["policy_index"]), float(m["sigma"]))
            if key not in parts:
                continue  # a sigma of an earlier sweep: kept, counted in its keys
            parts[key].kept += 1
            parts[key].attempts = max(parts[key].attempts, int(m["attempt"]) + 1)


def augment(out: str | Path, options: AugmentOptions,
            progress: Callable[[int, int], None] | None = None) -> AugmentSummary:
    """Write (or continue) the augmentation ``options`` describe into ``out``."""
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_rollouts.backends import running
    from dq_rollouts.engine import Stream, run_streams
    from dq_rollouts.worker import env_args as recorded_env_args

    t0 = time.perf_counter()
    out = Path(out)
    sigmas = parse_sigmas(tuple(options.sigmas))
    ids = _identities(options.policies)  # unknown policies and missing files: refused here
    env = _env_for([options.policy_facts(s) for s in options.policies], options)
    fingerprint = _fingerprint(ids, env, options.seed)
    shares = options.shares()
    parts = {(p, s): AugmentPart(spec, s, f"policy_{p + 1}_{sigma_key(s)}", shares[p])
             for s in sigmas for p, spec in enumerate(options.policies)}
    _resume(out, fingerprint, parts)
    summary = AugmentSummary(str(out), list(parts.values()))
    summary.resumed = summary.kept

    def jobs(p: int, sigma: float) -> Callable[[int], EpisodeJob]:
        ident = ids[p]
        meta: tuple[tuple[str, Any], ...] = (
            ("policy_id", ident["spec"]), ("policy_index", p), ("sigma", sigma), ("augment_seed", options.seed),
            ("augment_fingerprint", fingerprint),
        ) + tuple((k, v) for k, v in (("policy_file", ident["file"]), ("policy_sha256", ident["sha256"])) if v)
        salt = round(sigma * 1e6)

        def make(i: int) -> EpisodeJob:
            return EpisodeJob(env, ident["spec"], derive_seed(options.seed, _RESET_STREAM, p, salt, i),
                              derive_seed(options.seed, _POLICY_STREAM, p, salt, i), sigma=sigma, record="success",
                              end_on_success=True, metadata=meta + (("attempt", i),))
        return make

    streams = [Stream(f"{options.policies[p]}@{s:g}", jobs(p, s), part.target, "successes", start=part.attempts,
                      already=part.kept, max_attempts=part.target * options.max_attempts_factor)
               for (p, s), part in parts.items()]
    part_of = {st.name: part for st, part in zip(streams, parts.values())}
    out.parent.mkdir(parents=True, exist_ok=True)
    env_args = None if out.exists() else recorded_env_args(env)
    with RobomimicWriter(out, env_args, mode="a" if out.exists() else "x") as writer:
        def on_result(stream: Stream, res: EpisodeResult) -> None:
            part = part_of[stream.name]
            part.attempts = res.job.index + 1
            summary.sim_steps += res.steps
            if res.success and res.record is not None:
                res.record.metadata["policy_seed"] = res.job.policy_seed
                writer.add_episode(res.record)
                part.kept += 1
            if progress is not None:
                progress(summary.kept, summary.attempts)

        if any(s.already < s.target for s in streams):
            with running(options.backend(specs=list(options.policies))) as backend:
                run_streams(streams, backend, on_result)
        writer.set_data_attr("dq_augmentation", json.dumps({**summary.to_dict(), "fingerprint": fingerprint,
                                                            "policies": ids, "env_id": env.env_id,
                                                            "horizon": env.horizon, "seed": options.seed}))
    _write_keys(out)
    summary.wall_s = time.perf_counter() - t0
    return summary


def _write_keys(out: Path) -> None:
    """Filter keys per policy and per sigma and, with several sigmas in the file, per both,
    from the demos' metadata (so keys of earlier runs into the same file stay complete)."""
    from dq_datasets.filter_keys import add_filter_keys
    from dq_datasets.protocol import open_reader

    keys: dict[str, list[str]] = {}
    sigmas: set[float] = set()
    with open_reader(out) as r:
        for demo in r.demos():
            m = r.metadata(demo)
            p, s = int(m["policy_index"]), float(m["sigma"])
            sigmas.add(s)
            for key in (f"policy_{p + 1}", sigma_key(s), f"policy_{p + 1}_{sigma_key(s)}"):
                keys.setdefault(key, []).append(demo)
    add_filter_keys(out, {key: names for key, names in keys.items() if "_sigma_" not in key or len(sigmas) > 1},
              overwrite=True)
