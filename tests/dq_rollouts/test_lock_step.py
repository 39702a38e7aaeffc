"""Episodes stepped in lock step (``envs_per_worker``): one batched policy call per step for a
group, each row's randomness from its own seed, one torch thread, and results that do not
depend on the worker count. Real simulator, real (tiny, freshly trained) checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dq_datasets.hdf5 import RobomimicReader
from dq_policies import Policy, PolicyError, RandomPolicy
from dq_policies.checkpoint import load_checkpoint_policy
from dq_rollouts import EvalOptions, evaluate
from dq_rollouts.worker import run_group
from tests.dq_policies.policy_data import DIMS, tiny_checkpoints

HORIZON = 12


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    return tiny_checkpoints(tmp_path_factory.mktemp("lock_step"))


class Counting(RandomPolicy):
    """A random policy that counts its calls and the torch threads it saw."""

    def __init__(self) -> None:
        super().__init__(policy_id="counting")
        self.calls = {"act": 0, "act_batch": 0}
        self.threads: set[int] = set()

    def act(self, obs):
        self.calls["act"] += 1
        self.threads.add(torch.get_num_threads())
        return super().act(obs)

    def act_batch(self, obs):
        self.calls["act_batch"] += 1
        self.threads.add(torch.get_num_threads())
        return super().act_batch(obs)


def test_a_group_is_one_batched_call_per_step_on_one_torch_thread():
    pol, before = Counting(), torch.get_num_threads()
    res = evaluate(pol, EvalOptions(episodes=4, horizon=HORIZON, envs_per_worker=4))
    assert res.n == 4 and all(e["steps"] == HORIZON for e in res.episodes)
    assert pol.calls == {"act": 0, "act_batch": HORIZON} and pol.threads == {1}
    assert torch.get_num_threads() == before
    pol = Counting()
    evaluate(pol, EvalOptions(episodes=3, horizon=HORIZON))
    assert pol.calls == {"act": 3 * HORIZON, "act_batch": 0} and pol.threads == {1}


def test_random_rows_are_the_episodes_run_alone(tmp_path):
    """RandomPolicy's rows draw exactly what one episode alone draws: every file is the same."""
    runs = {}
    for k in (1, 3):
        out = tmp_path / f"k{k}.hdf5"
        res = evaluate("random", EvalOptions(episodes=5, horizon=HORIZON, envs_per_worker=k, record=out))
        with RobomimicReader(out) as r:
            runs[k] = (res.episodes, [r.array(d, "actions") for d in r.demos()], [r.array(d, "states") for d in r.demos()])
    assert runs[1][0] == runs[3][0]
    assert all(np.array_equal(a, b) for a, b in zip(runs[1][1], runs[3][1], strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(runs[1][2], runs[3][2], strict=True))


@pytest.mark.parametrize("algo", ["bc_rnn", "diffusion"])
def test_a_checkpoint_row_depends_on_its_own_seed_and_inputs_only(checkpoints, algo):
    pol = load_checkpoint_policy(checkpoints[algo])
    rng = np.random.default_rng(0)
    obs = {k: rng.normal(size=(3, d)) for k, d in DIMS.items()}
    other = {k: v.copy() for k, v in obs.items()}
    for k in other:
        other[k][1:] = rng.normal(size=other[k][1:].shape)

    def rollout(o, seeds):
        pol.reset(seed=seeds, n=3)
        return np.stack([pol.act_batch(o) for _ in range(6)])

    a, b = rollout(obs, [11, 12, 13]), rollout(other, [11, 99, 98])
    assert np.array_equal(a[:, 0], b[:, 0])          # row 0: the same seed and inputs, the same actions
    assert not np.array_equal(a[:, 1], b[:, 1])
    assert np.array_equal(a, rollout(obs, [11, 12, 13]))  # deterministic
    with pytest.raises(PolicyError, match="2 seeds for n=3"):
        pol.reset(seed=[1, 2], n=3)


@pytest.mark.parametrize("algo", ["bc_rnn", "diffusion"])
def test_checkpoint_groups_give_the_same_episodes_for_any_worker_count(checkpoints, algo):
    spec = str(checkpoints[algo])  # the test file's env_args are not a real env's: name the env
    opts = EvalOptions(episodes=3, horizon=HORIZON, envs_per_worker=2, env_id="DQ/Square-v0")
    one = evaluate(spec, opts)
    two = evaluate(spec, dataclasses.replace(opts, workers=2))
    assert one.episodes == two.episodes and one.env_steps == 3 * HORIZON


def test_a_policy_outside_the_protocol_is_refused_with_what_it_lacks():
    class Bare:
        policy_id = "bare"

        def reset(self, *, seed=None, env=None, n=1):
            pass

        def act(self, obs):
            return np.zeros(7)

    from dq_rollouts.evaluate import eval_jobs
    from dq_rollouts.jobs import EnvSpec

    job = eval_jobs("bare", EnvSpec("DQ/Square-v0", HORIZON), EvalOptions(episodes=1))(0)
    with pytest.raises(PolicyError, match=r"lacks \['max_batch', 'act_batch', 'done', 'episode_info'\]"):
        run_group([job], Bare())  # type: ignore[list-item]
    assert isinstance(RandomPolicy(), Policy) and not isinstance(Bare(), Policy)
