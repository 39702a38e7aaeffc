"""Collection on the real simulator: determinism across worker counts, resume, filter keys."""

from __future__ import annotations

import numpy as np
import pytest

from dq_collect import collect, load_recipe
from dq_collect.recipe import preset_names
from dq_datasets.hdf5 import RobomimicReader

TINY = """
name = "tiny"
env_id = "DQ/Square-v0"
max_episode_steps = 400
episodes_per_operator = 2
valid_fraction = 0.25
size_percents = [50]
[[operators]]
tier = "better"
count = 1
[[operators]]
tier = "okay"
count = 1
"""


@pytest.fixture(scope="module")
def tiny_recipe(tmp_path_factory):
    path = tmp_path_factory.mktemp("recipe") / "tiny.toml"
    path.write_text(TINY)
    return load_recipe(path)


def _content(path):
    with RobomimicReader(path) as r:
        demos = r.demos()
        eps = [r.episode(d) for d in demos]
        metas = [r.metadata(d) for d in demos]
        masks = {k: r.mask(k) for k in r.filter_keys()}
        return demos, eps, metas, masks


@pytest.fixture(scope="module")
def sequential(tiny_recipe, tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "tiny.hdf5"
    summary = collect(tiny_recipe, out, seed=3, workers=1)
    return out, summary


def test_presets_load():
    assert {"square-mh", "square-ph"} <= set(preset_names())
    mh = load_recipe("square-mh")
    assert mh.total_episodes == 300 and mh.max_episode_steps == 500
    assert [s.name for s in mh.operators] == [
        "better_operator_1", "better_operator_2", "okay_operator_1", "okay_operator_2",
        "worse_operator_1", "worse_operator_2",
    ]
    ph = load_recipe("square-ph")
    assert ph.total_episodes == 200 and [s.tier for s in ph.operators] == ["proficient"]


def test_bad_recipe(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nenv_id = "DQ/Square-v0"\n[[operators]]\ntier = "guru"\n')
    with pytest.raises(ValueError, match="guru") as e:
        load_recipe(bad)
    assert "max_episode_steps" in str(e.value) and str(bad) in str(e.value)
    with pytest.raises(FileNotFoundError, match="presets"):
        load_recipe("nope")


def test_collected_file(sequential, tiny_recipe):
    out, summary = sequential
    demos, eps, metas, masks = _content(out)
    assert demos == ["demo_0", "demo_1", "demo_2", "demo_3"] and summary.kept == 4
    assert [m["operator"] for m in metas] == ["better_operator_1"] * 2 + ["okay_operator_1"] * 2
    for ep, m in zip(eps, metas):
        assert ep.successes is not None and ep.successes[-1] and m["success"] and m["tier"] in ("better", "okay")
        assert m["attempts"] >= 1 and m["attempt"] == m["attempts"] - 1 and isinstance(m["reset_seed"], int)
        assert ep.num_samples <= 400 and ep.states is not None and ep.states.shape[1] == 45
    assert masks["better"] == ["demo_0", "demo_1"] and masks["okay_operator_1"] == ["demo_2", "demo_3"]
    assert masks["okay_better"] == demos
    assert sorted(masks["train"] + masks["valid"]) == demos and len(masks["valid"]) == 1
    assert len(masks["50_percent"]) == 2 and "worse" not in masks
    for o in summary.operators:
        assert o.attempts >= o.kept == 2 and o.discarded == o.attempts - 2


def test_same_file_with_two_workers(sequential, tiny_recipe, tmp_path):
    out2 = tmp_path / "par.hdf5"
    collect(tiny_recipe, out2, seed=3, workers=2)
    d1, e1, m1, k1 = _content(sequential[0])
    d2, e2, m2, k2 = _content(out2)
    assert d1 == d2 and k1 == k2
    for a, b, ma, mb in zip(e1, e2, m1, m2):
        assert a.states is not None and b.states is not None
        assert np.array_equal(a.actions, b.actions) and np.array_equal(a.states, b.states)
        assert ma["reset_seed"] == mb["reset_seed"] and ma["attempts"] == mb["attempts"]


def test_resume_after_interruption(sequential, tiny_recipe, tmp_path):
    out = tmp_path / "resumed.hdf5"

    class Stop(Exception):
        pass

    def stop_after_first(summary):
        if summary.kept >= 1:
            raise Stop

    with pytest.raises(Stop):
        collect(tiny_recipe, out, seed=3, workers=1, progress=stop_after_first)
    with RobomimicReader(out) as r:
        assert 1 <= len(r.demos()) < 4
    summary = collect(tiny_recipe, out, seed=3, workers=1)
    assert summary.resumed_demos >= 1 and summary.kept == 4
    d1, e1, _, k1 = _content(sequential[0])
    d2, e2, _, k2 = _content(out)
    assert d1 == d2 and k1 == k2
    assert all(np.array_equal(a.actions, b.actions) for a, b in zip(e1, e2))
    with pytest.raises(ValueError, match="another recipe or seed"):
        collect(tiny_recipe, out, seed=4, workers=1)


def test_packaged_presets_are_the_user_facing_copies(project_root):
    from dq_collect.recipe import preset_text

    copies = sorted(p.stem for p in (project_root / "datasets").glob("*.toml"))
    assert copies == preset_names()
    for name in copies:
        assert preset_text(name) == (project_root / "datasets" / f"{name}.toml").read_text()


@pytest.mark.parametrize("env_id,why", [("DQ/Lift-v0", "no scripted operator"), ("Nope-v3", "not a registered env")])
def test_recipe_for_a_task_without_operators_is_refused(tmp_path, env_id, why):
    from dq_errors import InvalidArgument

    path = tmp_path / "r.toml"
    path.write_text(TINY.replace("DQ/Square-v0", env_id))
    with pytest.raises(InvalidArgument, match=why):
        load_recipe(path)


WORSE_ONE = """
name = "worse-one"
env_id = "DQ/Square-v0"
max_episode_steps = 300
episodes_per_operator = 1
valid_fraction = 0.0
size_percents = []
[[operators]]
tier = "worse"
count = 1
"""


def test_keep_failures_writes_failed_attempts_apart(tmp_path):
    # At dataset seed 7 this operator's attempt 0 fails within 300 steps and attempt 1 succeeds
    # (operator models 6 and 7; the seed is picked for that, so a model change may need another one).
    path = tmp_path / "worse.toml"
    path.write_text(WORSE_ONE)
    summary = collect(load_recipe(path), tmp_path / "w.hdf5", seed=7, keep_failures=True)
    assert summary.kept == 1 and summary.failed_written == 1 and summary.operators[0].attempts == 2
    with RobomimicReader(tmp_path / "w.hdf5") as r:
        assert r.demos() == ["demo_0", "demo_1"]
        assert r.metadata("demo_0")["success"] is False and r.metadata("demo_1")["success"] is True
        assert r.metadata("demo_0")["attempt"] == 0 and not r.array("demo_0", "successes")[-1]
        assert r.mask("failed") == ["demo_0"]
        assert r.mask("worse") == r.mask("worse_operator_1") == r.mask("train") == ["demo_1"]
    again = collect(load_recipe(path), tmp_path / "w.hdf5", seed=7, keep_failures=True)  # resumes: nothing to do
    assert again.resumed_demos == 1 and again.operators[0].attempts == 2
