"""What the driver of a rollout command does before the episodes: it reads a checkpoint's
metadata without building the model when the episodes run elsewhere, loads the policy once when
they run in process (and again only when the file changed), and knows the env_args a file will
record without building an env."""

from __future__ import annotations

import json
import os

import pytest

import dq_policies.registry as registry
from dq_policies.checkpoint import CheckpointPolicy
from dq_rollouts import EvalOptions, evaluate
from dq_rollouts.jobs import EnvSpec
from dq_rollouts.worker import cached_policy, env_args, make_env
from tests.dq_policies.policy_data import tiny_checkpoints


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return tiny_checkpoints(tmp_path_factory.mktemp("ckpt"), ("bc_rnn",))["bc_rnn"]


@pytest.fixture
def counted_loads(monkeypatch):
    loads: list[str] = []
    real = registry.load_policy

    def load(spec, **kwargs):
        loads.append(spec)
        return real(spec, **kwargs)

    monkeypatch.setattr(registry, "load_policy", load)
    return loads


@pytest.mark.parametrize("spec", [
    EnvSpec("DQ/Square-v0", 50),
    EnvSpec("DQ/Lift-v0", 50),
    EnvSpec("DQ/Square-v0", 50, env_kwargs_json=json.dumps({"env_name": "NutAssemblySquare", "robots": ["Panda"],
                                                            "control_freq": 20, "horizon": 500})),
])
def test_env_args_without_an_env_are_the_built_envs(spec):
    assert env_args(spec) == make_env(spec).unwrapped.env_metadata()


def test_in_process_evaluation_loads_the_policy_once(checkpoint, counted_loads):
    opts = EvalOptions(episodes=2, horizon=10, seed=1, env_id="DQ/Square-v0")
    first = evaluate(str(checkpoint), opts)
    assert counted_loads == [str(checkpoint)]  # the driver's env facts and both episodes: one load
    evaluate(str(checkpoint), opts)
    assert counted_loads == [str(checkpoint)]
    st = checkpoint.stat()
    os.utime(checkpoint, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # a rewritten checkpoint
    again = evaluate(str(checkpoint), opts)
    assert counted_loads == [str(checkpoint)] * 2
    assert again.episodes == first.episodes


def test_a_driver_with_workers_builds_no_model(checkpoint, counted_loads, tmp_path):
    before = len(counted_loads)
    res = evaluate(str(checkpoint), EvalOptions(episodes=2, horizon=10, seed=1, env_id="DQ/Square-v0", workers=2,
                                                       record=tmp_path / "r.hdf5"))
    assert len(counted_loads) == before  # the workers loaded it; this process only read its metadata
    assert res.n == 2 and res.horizon == 10
    meta = registry.policy_metadata(str(checkpoint))
    assert meta["algo"] == "bc_rnn" and "env_args" in meta
    loaded = cached_policy(str(checkpoint))
    assert isinstance(loaded, CheckpointPolicy) and loaded.metadata == meta


def test_robomimic_env_args_without_env_name_in_env_kwargs_rebuild_the_env():
    """robomimic writes ``env_name`` beside ``env_kwargs``, not in them."""
    from dq_envs.config import TASKS
    from dq_envs.robosuite_env import robosuite_kwargs

    kwargs = {k: v for k, v in robosuite_kwargs(TASKS["Square"]).items() if k != "env_name"}
    spec = EnvSpec.from_env_args({"env_name": "NutAssemblySquare", "type": 1, "env_kwargs": kwargs}, 30)
    built = make_env(spec).unwrapped.env_metadata()
    assert built["env_name"] == "NutAssemblySquare" and env_args(spec) == built
