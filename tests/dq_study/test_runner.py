"""The real runner's checks that need no training: training-config overrides, refused with their line."""

from __future__ import annotations

import pytest

from dq_errors import InvalidArgument
from dq_study.cells import CellRunner
from dq_study.config import StudyConfigError, load_config
from dq_study.runner import PolicyRunner, apply_overrides
from dq_study.study import prepare

from .conftest import write_study

LOADER = "dq_study.testing:load_toml_dict"


def test_overrides_checked_against_the_training_config(data):
    extra = "\n[architectures.bc_rnn.overrides]\ntrain.epochs = 3\ntrain.epochz = 4\n"
    path = write_study(data["dir"], extra=extra)
    runner = PolicyRunner(config_loader=LOADER)
    assert isinstance(runner, CellRunner)
    problems = runner.check(load_config(path))
    assert len(problems) == 1
    line = path.read_text().splitlines().index("train.epochz = 4") + 1
    assert problems[0].line == line and "no key 'epochz'" in problems[0].message
    with pytest.raises(StudyConfigError, match="epochz"):
        prepare(path, data["dir"] / "out", runner)  # refused before any cell exists
    assert not (data["dir"] / "out").exists()


def test_good_overrides_apply(data):
    path = write_study(data["dir"], extra="\n[architectures.bc_rnn.overrides]\ntrain.epochs = 3\n")
    cfg = load_config(path)
    runner = PolicyRunner(config_loader=LOADER)
    assert runner.check(cfg) == []
    assert runner.load(cfg.architectures["bc_rnn"]) == {"train": {"epochs": 3}}
    assert cfg.architectures["bc_rnn"].overrides == (("train.epochs", 3),)


def test_override_type_mismatch_refused():
    with pytest.raises(InvalidArgument, match="expected int"):
        apply_overrides({"train": {"epochs": 2}}, {"train.epochs": "many"})
    with pytest.raises(InvalidArgument, match="not a config table"):
        apply_overrides({"train": {"epochs": 2}}, {"train.epochs.x": 1})


def test_override_errors_name_their_key_by_type() -> None:
    from dataclasses import dataclass

    from dq_errors import InvalidArgument
    from dq_study.runner import OverrideError, apply_overrides

    @dataclass(frozen=True)
    class Cfg:
        epochs: int = 1

    with pytest.raises(OverrideError) as err:
        apply_overrides(Cfg(), {"optim.lr": 1.0})
    assert err.value.key == "optim.lr" and isinstance(err.value, InvalidArgument)
    assert str(err.value).startswith("override 'optim.lr': Cfg has no field 'optim'")
