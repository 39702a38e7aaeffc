"""Study conditions over LeRobot v3.0 folders written by DQ's export select what they select
over the robomimic files they came from, with the same content digests."""

from __future__ import annotations

from dq_datasets.lerobot import export_lerobot
from dq_study.conditions import resolve
from dq_study.config import load_config
from dq_study.identity import demo_digests, view_digests

from .conftest import STUDY, write_study


def test_conditions_over_lerobot_folders_match_the_hdf5(data, tmp_path) -> None:
    d = data["dir"]
    export_lerobot(data["mh"], d / "mh_lr", state_keys=("robot0_eef_pos",), fps=20)
    export_lerobot(data["aug"], d / "aug_lr", state_keys=("robot0_eef_pos",), fps=20)
    text = STUDY.replace('path = "mh.hdf5"', 'path = "mh_lr"').replace('path = "aug.hdf5"', 'path = "aug_lr"')
    ref = resolve(load_config(write_study(d)))
    views = resolve(load_config(write_study(d, text, name="study_lr.toml")))
    assert set(views) == set(ref) and len(views[("mh_plus_aug", 0)]) == 38
    for key, view in views.items():
        assert view.names == ref[key].names, key
        assert [s.name for s in view.sources] == [s.name.replace(".hdf5", "_lr") for s in ref[key].sources]
    cache = tmp_path / "digests"
    assert demo_digests(d / "mh_lr", cache) == demo_digests(data["mh"], cache)
    assert view_digests(views[("random_10", 0)], cache) == view_digests(ref[("random_10", 0)], cache)
    assert len(list(cache.iterdir())) == 2  # one cache file per dataset version
