"""The rollout engine: run policies in DQ envs for given seeds, optionally with action noise,
optionally recorded - the one workload behind collection, evaluation and augmentation.

* :mod:`dq_rollouts.jobs` - :class:`EpisodeJob` (env, policy spec, seeds, sigma, recording),
  :class:`EnvSpec`, :class:`EpisodeResult`;
* :mod:`dq_rollouts.worker` - :func:`run_episode`, what every backend runs;
* :mod:`dq_rollouts.backends` - in-process and local-process backends
  (:mod:`dq_rollouts.ray_backend`: Ray tasks on a cluster);
* :mod:`dq_rollouts.engine` - :class:`Stream` plans and :func:`run_streams`, results in a
  deterministic order to one consumer in the driver;
* :mod:`dq_rollouts.evaluate` - :func:`evaluate`, :func:`make_evaluator`;
* :mod:`dq_rollouts.augment` - noisy-rollout augmentation into HDF5.

Sits above ``dq_envs``, ``dq_wrappers``, ``dq_datasets`` and ``dq_policies``.
"""

from dq_rollouts.backends import Backend, InProcessBackend, ProcessBackend, make_backend
from dq_rollouts.engine import Stream, StreamState, run_streams
from dq_rollouts.evaluate import (
    EvalOptions,
    EvalResult,
    evaluate,
    make_evaluator,
    wilson_interval,
)
from dq_rollouts.jobs import EnvSpec, EpisodeJob, EpisodeResult, derive_seed
from dq_rollouts.worker import run_episode

__all__ = [
    "Backend",
    "EnvSpec",
    "EpisodeJob",
    "EpisodeResult",
    "EvalOptions",
    "EvalResult",
    "InProcessBackend",
    "ProcessBackend",
    "Stream",
    "StreamState",
    "derive_seed",
    "evaluate",
    "make_backend",
    "make_evaluator",
    "run_episode",
    "run_streams",
    "wilson_interval",
]
