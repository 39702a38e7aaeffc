"""The rollout engine: run policies in DQ envs for given seeds, optionally with action noise,
optionally recorded - the one workload behind collection, evaluation and augmentation.

What a user calls is here: :func:`evaluate` / :class:`EvalOptions` (``dq evaluate``),
:func:`make_evaluator` (a trainer's callback), :func:`augment` / :class:`AugmentOptions`
(``dq augment``), :func:`final_evaluation` (the chosen checkpoint on fresh episodes). Both option
classes extend :class:`RunSettings` (seed, workers, ray, env id, horizon: :mod:`dq_rollouts.settings`),
which collection (``dq_collect``) uses too. The engine itself lives in submodules:

* :mod:`dq_rollouts.jobs` - :class:`~dq_rollouts.jobs.EpisodeJob` (env, policy spec, seeds,
  sigma, recording), :class:`~dq_rollouts.jobs.EnvSpec`, :class:`~dq_rollouts.jobs.EpisodeResult`;
* :mod:`dq_rollouts.worker` - :func:`~dq_rollouts.worker.run_group`, what every backend runs;
* :mod:`dq_rollouts.backends` - in-process and local-process backends
  (:mod:`dq_rollouts.ray_backend`: Ray tasks on a cluster);
* :mod:`dq_rollouts.engine` - :class:`~dq_rollouts.engine.Stream` plans and
  :func:`~dq_rollouts.engine.run_streams`, results in a deterministic order to one consumer.

Sits above ``dq_envs``, ``dq_wrappers``, ``dq_datasets`` and ``dq_policies``.
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_rollouts.augment import AugmentOptions, AugmentSummary, augment
from dq_rollouts.evaluate import (
    EvalOptions,
    EvalResult,
    evaluate,
    make_evaluator,
    wilson_interval,
)
from dq_rollouts.selection import final_evaluation
from dq_rollouts.settings import RunSettings

__all__ = [
    "AugmentOptions",
    "AugmentSummary",
    "EvalOptions",
    "EvalResult",
    "RunSettings",
    "augment",
    "evaluate",
    "final_evaluation",
    "make_evaluator",
    "wilson_interval",
]
