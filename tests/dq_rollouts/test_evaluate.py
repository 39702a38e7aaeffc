"""Evaluation on the real simulator: the scripted expert through `dq evaluate`, worker-count
independence, failing policies, recording, and the trainer's evaluator callback."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from dq_cli.main import app
from dq_datasets.hdf5 import RobomimicReader
from dq_errors import InvalidArgument
from dq_policies import Policy, PolicyError
from dq_rollouts import EvalOptions, evaluate, make_evaluator, wilson_interval

runner = CliRunner()


def test_scripted_expert_succeeds_on_10_of_10_seeds(tmp_path):
    out = tmp_path / "eval.json"
    res = runner.invoke(app, ["evaluate", "scripted:expert", "--episodes", "10", "--seed", "0", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["successes"] == 10 and data["success_rate"] == 1.0 and data["mean_stage"] == 4.0
    assert data["success_ci95"] == pytest.approx(list(wilson_interval(10, 10)))
    assert len({e["reset_seed"] for e in data["episodes"]}) == 10
    assert all(e["success"] and 50 < e["steps"] < 400 and e["error"] is None for e in data["episodes"])
    assert "10/10" in res.output


def test_same_episodes_for_one_and_two_workers(tmp_path):
    opts = {"episodes": 4, "seed": 7, "horizon": 40, "sigma": 0.1}
    one = evaluate("scripted:okay-3", EvalOptions(workers=1, record=tmp_path / "one.hdf5", **opts))
    two = evaluate("scripted:okay-3", EvalOptions(workers=2, record=tmp_path / "two.hdf5", **opts))
    assert one.episodes == two.episodes and one.n == 4
    assert len({e["reset_seed"] for e in one.episodes}) == 4
    assert all(e["steps"] == 40 and not e["success"] for e in one.episodes)  # the horizon ended them
    with RobomimicReader(tmp_path / "one.hdf5") as a, RobomimicReader(tmp_path / "two.hdf5") as b:
        assert a.demos() == b.demos() and len(a.demos()) == 4
        for d in a.demos():
            for f in ("actions", "executed_actions", "states", "obs/object"):
                assert np.array_equal(a.array(d, f), b.array(d, f)), (d, f)
            assert not np.array_equal(a.array(d, "actions"), a.array(d, "executed_actions"))  # noise on, clean labels
            assert a.metadata(d)["sigma"] == 0.1 and a.metadata(d)["policy_id"] == "scripted:okay-3"


class Faulty(Policy):
    """Raises in episode 0, returns a wrong shape in episode 1, NaN in episode 2, zeros after."""

    policy_id = "faulty"

    def __init__(self) -> None:
        self.episode = -1

    def reset(self, *, seed=None, env=None, n=1) -> None:
        self.episode += 1

    def act(self, obs):
        if self.episode == 0:
            raise RuntimeError("boom")
        if self.episode == 1:
            return np.zeros(6)
        if self.episode == 2:
            return np.full(7, np.nan)
        return np.zeros(7)

    def act_batch(self, obs):
        raise NotImplementedError


def test_failing_policy_fails_its_episodes_only():
    res = evaluate(Faulty(), EvalOptions(episodes=4, horizon=12))
    errors = [e["error"] for e in res.episodes]
    assert "RuntimeError: boom" in errors[0] and "shape (6,)" in errors[1] and "non-finite" in errors[2]
    assert errors[3] is None and res.episodes[3]["steps"] == 12 and res.failures.keys() == {0, 1, 2}
    assert res.success_rate == 0.0


def test_evaluator_callback_on_an_in_memory_policy():
    from dq_policies import RandomPolicy

    evaluator = make_evaluator(2, seed=1, horizon=15)
    a = evaluator(RandomPolicy(policy_id="rnd"), 50)
    b = evaluator(RandomPolicy(policy_id="rnd"), 100)
    assert {"success_rate", "mean_stage", "episodes"} <= a.keys() and a["epoch"] == 50
    assert a["episodes"] == b["episodes"] and len(a["episodes"]) == 2  # the same episodes every epoch


def test_bad_input_refused_before_work(tmp_path, assert_cli_error):
    with pytest.raises(PolicyError):
        evaluate("no_such_policy", EvalOptions(episodes=1))
    with pytest.raises(InvalidArgument, match="sigma"):
        EvalOptions(sigma=-1)
    res = runner.invoke(app, ["evaluate", "no_such_policy", "--episodes", "1"])
    assert_cli_error(res, 1, "unknown policy")


def test_env_and_horizon_come_from_the_policy_metadata():
    from dq_policies import RandomPolicy
    from dq_rollouts.evaluate import policy_env
    from dq_rollouts.jobs import EnvSpec
    from dq_rollouts.worker import make_env

    policy = RandomPolicy(policy_id="ckpt-like")
    policy.env_args = make_env(EnvSpec("DQ/Square-v0", 400)).unwrapped.env_metadata()  # type: ignore[attr-defined]
    policy.rollout_horizon = 17  # type: ignore[attr-defined]
    assert policy_env(policy) == (policy.env_args, 17)  # type: ignore[attr-defined]
    res = evaluate(policy, EvalOptions(episodes=1, horizon=300))
    assert res.env_id == "DQ/Square-v0" and res.horizon == 17 and res.episodes[0]["steps"] == 17


def test_default_env_and_horizon_come_from_the_suites_registry():
    import gymnasium as gym

    import dq_envs  # noqa: F401
    from dq_envs.config import DEFAULT_ENV_ID
    from dq_rollouts.evaluate import env_spec

    spec = env_spec(None, None, None)
    assert spec.env_id == DEFAULT_ENV_ID and spec.horizon == gym.spec(DEFAULT_ENV_ID).max_episode_steps
    lift = env_spec({"env_name": "Lift", "env_kwargs": {}}, None, None)
    assert lift.env_id == "DQ/Lift-v0" and lift.horizon == gym.spec("DQ/Lift-v0").max_episode_steps
    assert env_spec(None, 123, "DQ/Can-v0").horizon == 123
