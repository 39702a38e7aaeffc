"""Training configurations as TOML files, parsed into frozen dataclasses.

A config file has a top level (``algo``, ``obs_keys``), a ``[train]`` table (schedule, optimiser,
evaluation) and a ``[model]`` table whose fields depend on ``algo`` (:class:`BCRNNModel`,
:class:`BCMLPModel`, :class:`DiffusionModel`). Unknown keys, values of the wrong type and
impossible combinations are all refused at once with a :class:`ConfigError` naming
``file:line`` and the key of each (:mod:`dq_config`). The packaged configs ship in
``dq_policies/configs/`` (read with ``importlib.resources``) and load by name:

>>> cfg = load_config("bc_rnn_cpu")
>>> cfg.algo, cfg.model.seq_length
('bc_rnn', 10)
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from dq_config import Checker, ConfigProblems, Problem, read_toml
from dq_config import ConfigUnreadable as TomlUnreadable
from dq_envs.config import POLICY_OBS_KEYS
from dq_policies.protocol import PolicyError

__all__ = [
    "ALGORITHMS", "BCMLPModel", "BCRNNModel", "ConfigError", "ConfigUnreadable", "DiffusionModel", "PolicyConfig", "TrainOptions",
    "config_from_dict", "config_names", "load_config",
]

CONFIG_DIR = resources.files("dq_policies") / "configs"
Algo = Literal["bc_rnn", "bc_mlp", "diffusion"]
#: The algorithms a training config may name.
ALGORITHMS: tuple[str, ...] = typing.get_args(Algo)


class ConfigError(ConfigProblems, PolicyError):
    """A training config is malformed (unknown key, wrong type, impossible value); ``problems``
    lists every one. Keys are written as in the file: ``[train].epochs``, ``algo``."""

    what = "training config"

    @staticmethod
    def render_key(path: tuple[str, ...]) -> str:
        return f"[{path[0]}]" + "".join(f".{k}" for k in path[1:]) if len(path) > 1 else ".".join(path)


class ConfigUnreadable(ConfigError, TomlUnreadable):
    """A training config file that cannot be read or is not valid TOML (UTF-8): unreadable input (CLI exit 2)."""


@dataclass(frozen=True)
class TrainOptions:
    """The schedule. An epoch is ``steps_per_epoch`` gradient steps (robomimic's
    ``epoch_every_n_steps``), not a pass over the data."""

    epochs: int = 2000
    steps_per_epoch: int = 100
    batch_size: int = 100
    lr: float = 1e-4
    weight_decay: float = 0.0
    #: "constant", or "cosine" with ``warmup_steps`` linear warm-up (diffusers' schedule).
    lr_schedule: Literal["constant", "cosine"] = "constant"
    warmup_steps: int = 0
    grad_clip: float = 0.0           # 0: no clipping
    #: Normalise observations with the training set's statistics (robomimic's
    #: ``hdf5_normalize_obs``, default off for BC; Diffusion Policy scales them to [-1, 1]).
    normalize_obs: bool = False
    eval_every: int = 50             # epochs between evaluator calls (0: never)
    eval_episodes: int = 50          # passed to the evaluator through the TrainResult log
    checkpoint_every: int = 50       # epochs between kept snapshots (``last`` is written every epoch)
    validate: bool = True
    valid_fraction: float = 0.1      # seeded view split when the file has no ``valid`` filter key
    valid_batches: int = 10          # batches of the validation set per epoch (at most)


@dataclass(frozen=True)
class BCRNNModel:
    """robomimic BC-RNN-GMM (Mandlekar et al. 2021, robomimic ``bc_rnn`` defaults)."""

    rnn_hidden: int = 400
    rnn_layers: int = 2
    seq_length: int = 10             # training window and rollout hidden-state reset horizon
    actor_layers: tuple[int, ...] = ()
    gmm_modes: int = 5
    min_std: float = 1e-4
    low_noise_eval: bool = True


@dataclass(frozen=True)
class BCMLPModel:
    """A plain MLP behaviour-cloning policy with an L2 loss (robomimic ``bc``), for quick checks."""

    hidden: tuple[int, ...] = (1024, 1024)


@dataclass(frozen=True)
class DiffusionModel:
    """Diffusion Policy with a 1-D temporal conv UNet and FiLM conditioning (Chi et al. 2023)."""

    obs_horizon: int = 2
    action_horizon: int = 8
    prediction_horizon: int = 16
    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    step_embed_dim: int = 256
    train_steps: int = 100           # DDPM timesteps (squaredcos_cap_v2, epsilon, clip_sample)
    inference: Literal["ddpm", "ddim"] = "ddpm"
    inference_steps: int = 100       # 10 with "ddim"
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999


ModelConfig = BCRNNModel | BCMLPModel | DiffusionModel
MODEL_CLASSES: dict[str, type] = {"bc_rnn": BCRNNModel, "bc_mlp": BCMLPModel, "diffusion": DiffusionModel}


@dataclass(frozen=True)
class PolicyConfig:
    """One training config: algorithm, observation keys, schedule and model."""

    algo: Algo
    model: ModelConfig
    train: TrainOptions = field(default_factory=TrainOptions)
    obs_keys: tuple[str, ...] = POLICY_OBS_KEYS
    name: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def with_epochs(self, epochs: int) -> PolicyConfig:
        return dataclasses.replace(self, train=dataclasses.replace(self.train, epochs=epochs))

    def trains_as(self, other: PolicyConfig) -> bool:
        """Whether a run of this config is a run of ``other``: equal but for ``train.eval_episodes``
        (the episodes ``dq train``'s evaluator plays; the trainer never reads it)."""
        return dataclasses.replace(self, train=dataclasses.replace(self.train, eval_episodes=other.train.eval_episodes)) == other


# ---------------------------------------------------------------------------- parsing
_TOP = ("algo", "model", "train", "obs_keys", "name")


def config_from_dict(data: dict[str, Any], *, source: str = "<config>", text: str | None = None) -> PolicyConfig:
    """A :class:`PolicyConfig` from a parsed TOML (or checkpoint JSON) dict; strict. ``text``: the
    TOML text, for line numbers. Every problem is reported at once in one :class:`ConfigError`."""
    if not isinstance(data, dict):
        raise ConfigError(source, [Problem((), "a config must be a table")])
    c = Checker(text)
    c.unknown(data, (), _TOP)
    algo = None
    if "algo" not in data:
        c.add(("algo",), f"missing key (one of {', '.join(ALGORITHMS)})")
    else:
        _, algo = c.value(data["algo"], Algo, ("algo",))
    model = c.build(MODEL_CLASSES[algo], data.get("model", {}), ("model",), int_minimum=0) if algo else None
    train = c.build(TrainOptions, data.get("train", {}), ("train",), int_minimum=0)
    _, obs_keys = c.value(data.get("obs_keys", list(POLICY_OBS_KEYS)), tuple[str, ...], ("obs_keys",))
    _, name = c.value(data.get("name", ""), str, ("name",))
    if c.problems:
        raise ConfigError(source, c.problems)
    cfg = PolicyConfig(algo=algo, model=model, train=train, obs_keys=obs_keys, name=name)  # type: ignore[arg-type]
    _validate(c, cfg)
    if c.problems:
        raise ConfigError(source, c.problems)
    return cfg


def _validate(c: Checker, cfg: PolicyConfig) -> None:
    """The checks across fields (a well-typed config can still be impossible)."""
    t = cfg.train
    for key in ("epochs", "steps_per_epoch", "batch_size"):
        if getattr(t, key) < 1:
            c.add(("train", key), f"must be >= 1, got {getattr(t, key)}")
    if not 0.0 < t.valid_fraction < 1.0:
        c.add(("train", "valid_fraction"), f"must be in (0, 1), got {t.valid_fraction}")
    if not cfg.obs_keys:
        c.add(("obs_keys",), "must name at least one observation key")
    m = cfg.model
    if isinstance(m, DiffusionModel):
        if not 1 <= m.obs_horizon <= m.prediction_horizon or m.obs_horizon - 1 + m.action_horizon > m.prediction_horizon:
            c.add(("model",), "needs obs_horizon - 1 + action_horizon <= prediction_horizon, "
                  f"got {m.obs_horizon}, {m.action_horizon}, {m.prediction_horizon}")
        if m.prediction_horizon % (2 ** (len(m.down_dims) - 1)):
            c.add(("model", "prediction_horizon"), f"{m.prediction_horizon} must be divisible by "
                  f"2**(len(down_dims) - 1) = {2 ** (len(m.down_dims) - 1)}")
        if any(d % m.n_groups for d in m.down_dims):
            c.add(("model", "down_dims"), f"{m.down_dims} must be multiples of n_groups {m.n_groups}")
        if not 1 <= m.inference_steps <= m.train_steps:
            c.add(("model", "inference_steps"), f"must be in [1, train_steps], got {m.inference_steps}")
    if isinstance(m, BCRNNModel) and (m.seq_length < 1 or m.gmm_modes < 1 or m.rnn_layers < 1):
        c.add(("model",), "seq_length, gmm_modes and rnn_layers must be >= 1")


def config_names() -> list[str]:
    """Names of the packaged configs (``bc_rnn_cpu``, ...)."""
    return sorted(p.name.removesuffix(".toml") for p in CONFIG_DIR.iterdir() if p.name.endswith(".toml"))


def load_config(name_or_path: str | Path) -> PolicyConfig:
    """A config from a TOML path or a packaged config name."""
    path = Path(name_or_path)
    if not path.is_file():
        packaged = CONFIG_DIR / f"{name_or_path}.toml"
        if not packaged.is_file():
            raise ConfigError(name_or_path, [Problem((), f"neither a file nor a packaged config ({', '.join(config_names())})")])
        path = Path(str(packaged))
    text, data = read_toml(path, error=ConfigUnreadable)
    data.setdefault("name", path.stem)
    return config_from_dict(data, source=str(path), text=text)
