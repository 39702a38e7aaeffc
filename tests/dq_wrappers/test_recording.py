"""RecordEpisodes and SuccessOnly on the fake env: what is stored, composition order."""

from __future__ import annotations


import numpy as np
import pytest

from dq_wrappers import ActionNoise, RecordEpisodes, SuccessOnly


def run(env, n, action=None, seed=0, options=None):
    env.reset(seed=seed, options=options)
    for i in range(n):
        env.step(np.full(7, 0.1 * (i % 5)) if action is None else action)


def test_noise_inside_stores_clean_label_env_sees_noisy(echo_env):
    rec = RecordEpisodes(ActionNoise(echo_env(), sigma=0.3))
    clean = np.array([0.1, 0.2, -0.3, 0.0, 0.05, -0.05, 1.0])
    run(rec, 6, action=clean)
    rec.end_episode()
    ep = rec.episodes[0]
    assert np.array_equal(ep.actions, np.tile(clean, (6, 1)))  # the label is clean
    assert ep.next_obs is not None and ep.executed_actions is not None
    seen = ep.next_obs["executed"]  # what the env executed, echoed back
    assert np.array_equal(ep.executed_actions, seen)
    assert not np.allclose(seen[:, :6], clean[:6])


def test_noise_outside_would_store_the_noisy_action(echo_env):
    """The wrong order, shown: the recorder then sees the noisy action as the label."""
    env = ActionNoise(RecordEpisodes(echo_env()), sigma=0.3)
    clean = np.zeros(7)
    env.reset(seed=0)
    for _ in range(4):
        env.step(clean)
    rec = env.env
    assert isinstance(rec, RecordEpisodes)
    rec.end_episode()
    assert not np.allclose(rec.episodes[0].actions[:, :6], 0.0)
    assert rec.episodes[0].executed_actions is None


def test_record_contents_and_alignment(echo_env):
    rec = RecordEpisodes(echo_env(success_at=3), metadata={"operator": "op1", "tier": "better"})
    run(rec, 5, seed=7, options={"episode_metadata": {"sigma": 0.0}})
    rec.end_episode()
    ep = rec.episodes[0]
    assert ep.num_samples == 5
    assert ep.next_obs is not None and ep.states is not None and ep.successes is not None
    assert ep.task_stages is not None and rec.env_args is not None
    assert np.array_equal(ep.obs["t"][:, 0], np.arange(5)) and np.array_equal(ep.next_obs["t"][:, 0], np.arange(1, 6))
    assert np.array_equal(ep.states[:, 0], np.arange(5))  # states[t] belongs to obs[t]
    assert ep.successes.tolist() == [False, False, True, True, True]
    assert ep.dones.tolist() == [0, 0, 1, 1, 1]
    assert ep.rewards.tolist() == [0, 0, 1, 1, 1]
    assert ep.task_stages.tolist() == [1, 1, 4, 4, 4]
    assert ep.model_file == "<mujoco/>" and ep.seed == 7 and ep.executed_actions is None
    m = ep.metadata
    assert m["operator"] == "op1" and m["tier"] == "better" and m["sigma"] == 0.0
    assert m["reset_seed"] == 7 and m["placement_seed"] == 1234 and m["success"] is True
    assert m["max_task_stage"] == 4
    assert rec.env_args["env_name"] == "Echo"


def test_episode_boundaries(echo_env):
    rec = RecordEpisodes(echo_env(horizon=4))
    run(rec, 4)  # truncated at 4: finished at once
    assert len(rec.episodes) == 1
    run(rec, 2)
    run(rec, 3)  # reset ends the 2-step episode
    rec.reset(seed=1)  # ends the 3-step one; a reset with no steps records nothing
    rec.close()
    assert [e.num_samples for e in rec.episodes] == [4, 2, 3]
    with pytest.raises(RuntimeError, match="reset"):
        RecordEpisodes(echo_env()).step(np.zeros(7))


def test_unserialisable_metadata_fails_early(echo_env):
    with pytest.raises(TypeError):
        RecordEpisodes(echo_env(), metadata={"f": object()})


def test_success_only_counts(echo_env):
    kept = []

    class ListSink:
        def add_episode(self, episode):
            kept.append(episode)
            return f"demo_{len(kept) - 1}"

        def close(self):
            pass

    sink = SuccessOnly(ListSink())
    rec = RecordEpisodes(echo_env(success_at=3), sink=sink)
    run(rec, 5)  # succeeds
    run(rec, 2)  # fails
    run(rec, 4)  # succeeds
    rec.close()
    assert (sink.kept, sink.dropped, sink.attempts) == (2, 1, 3)
    assert sink.success_rate == pytest.approx(2 / 3)
    assert sink.kept_names == ["demo_0", "demo_1"] and rec.episode_names == ["demo_0", None, "demo_1"]
    assert [e.num_samples for e in kept] == [5, 4]
