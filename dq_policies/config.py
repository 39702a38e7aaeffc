"""Training configurations as TOML files, parsed into frozen dataclasses.

A config file has a top level (``algo``, ``obs_keys``), a ``[train]`` table (schedule, optimiser,
evaluation) and a ``[model]`` table whose fields depend on ``algo`` (:class:`BCRNNModel`,
:class:`BCMLPModel`, :class:`DiffusionModel`). Unknown keys and values of the wrong type are
refused with a :class:`ConfigError` naming the file and the key. The packaged configs live in
``dq_policies/configs/`` and load by name:

>>> cfg = load_config("bc_rnn_cpu")
>>> cfg.algo, cfg.model.seq_length
('bc_rnn', 10)
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dq_envs.config import POLICY_OBS_KEYS
from dq_errors import UnreadableInput
from dq_policies.protocol import PolicyError

__all__ = [
    "BCMLPModel", "BCRNNModel", "ConfigError", "ConfigUnreadable", "DiffusionModel", "PolicyConfig", "TrainOptions",
    "config_from_dict", "config_names", "load_config",
]

CONFIG_DIR = Path(__file__).parent / "configs"
Algo = Literal["bc_rnn", "bc_mlp", "diffusion"]


class ConfigError(PolicyError, ValueError):
    """A training config is malformed (unknown key, wrong type, impossible value)."""


class ConfigUnreadable(ConfigError, UnreadableInput):
    """A training config file that is not valid TOML (UTF-8): unreadable input (CLI exit 2)."""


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


# ---------------------------------------------------------------------------- parsing
def _check_value(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{where}: must be one of {list(typing.get_args(tp))}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: must be a list, got {type(value).__name__} {value!r}")
        (item,) = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return tuple(_check_value(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be a number, got {type(value).__name__} {value!r}")
        return float(value)
    if tp in (int, str, bool):
        if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
            raise ConfigError(f"{where}: must be {tp.__name__}, got {type(value).__name__} {value!r}")
        if isinstance(value, int) and not isinstance(value, bool) and value < 0:
            raise ConfigError(f"{where}: must be >= 0, got {value}")
        return value
    raise ConfigError(f"{where}: unsupported type {tp}")  # pragma: no cover - a bug in this module


def _build(cls: type, table: Any, where: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table, got {type(table).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(names)}")
    return cls(**{k: _check_value(v, hints[k], f"{where}.{k}") for k, v in table.items()})


def config_from_dict(data: dict[str, Any], *, source: str = "<config>") -> PolicyConfig:
    """A :class:`PolicyConfig` from a parsed TOML (or checkpoint JSON) dict; strict."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a config must be a table")
    allowed = {"algo", "model", "train", "obs_keys", "name"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {unknown}; known: {sorted(allowed)}")
    if "algo" not in data:
        raise ConfigError(f"{source}: missing key 'algo' (one of {sorted(MODEL_CLASSES)})")
    algo = _check_value(data["algo"], Algo, f"{source}: algo")
    model = _build(MODEL_CLASSES[algo], data.get("model", {}), f"{source}: [model]")
    train = _build(TrainOptions, data.get("train", {}), f"{source}: [train]")
    obs_keys = _check_value(data.get("obs_keys", list(POLICY_OBS_KEYS)), tuple[str, ...], f"{source}: obs_keys")
    name = _check_value(data.get("name", ""), str, f"{source}: name")
    cfg = PolicyConfig(algo=algo, model=model, train=train, obs_keys=obs_keys, name=name)
    _validate(cfg, source)
    return cfg


def _validate(cfg: PolicyConfig, source: str) -> None:
    t = cfg.train
    for key in ("epochs", "steps_per_epoch", "batch_size"):
        if getattr(t, key) < 1:
            raise ConfigError(f"{source}: [train].{key} must be >= 1, got {getattr(t, key)}")
    if not 0.0 < t.valid_fraction < 1.0:
        raise ConfigError(f"{source}: [train].valid_fraction must be in (0, 1), got {t.valid_fraction}")
    if not cfg.obs_keys:
        raise ConfigError(f"{source}: obs_keys must name at least one observation key")
    m = cfg.model
    if isinstance(m, DiffusionModel):
        if not 1 <= m.obs_horizon <= m.prediction_horizon or m.obs_horizon - 1 + m.action_horizon > m.prediction_horizon:
            raise ConfigError(f"{source}: [model] needs obs_horizon - 1 + action_horizon <= prediction_horizon, "
                              f"got {m.obs_horizon}, {m.action_horizon}, {m.prediction_horizon}")
        if m.prediction_horizon % (2 ** (len(m.down_dims) - 1)):
            raise ConfigError(f"{source}: [model].prediction_horizon {m.prediction_horizon} must be divisible by "
                              f"2**(len(down_dims) - 1) = {2 ** (len(m.down_dims) - 1)}")
        if any(d % m.n_groups for d in m.down_dims):
            raise ConfigError(f"{source}: [model].down_dims {m.down_dims} must be multiples of n_groups {m.n_groups}")
        if not 1 <= m.inference_steps <= m.train_steps:
            raise ConfigError(f"{source}: [model].inference_steps must be in [1, train_steps], got {m.inference_steps}")
    if isinstance(m, BCRNNModel) and (m.seq_length < 1 or m.gmm_modes < 1 or m.rnn_layers < 1):
        raise ConfigError(f"{source}: [model] seq_length, gmm_modes and rnn_layers must be >= 1")


def config_names() -> list[str]:
    """Names of the packaged configs (``bc_rnn_cpu``, ...)."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))


def load_config(name_or_path: str | Path) -> PolicyConfig:
    """A config from a TOML path or a packaged config name."""
    path = Path(name_or_path)
    if not path.is_file():
        packaged = CONFIG_DIR / f"{name_or_path}.toml"
        if not packaged.is_file():
            raise ConfigError(f"{name_or_path}: neither a file nor a packaged config ({', '.join(config_names())})")
        path = packaged
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigUnreadable(f"{path}: cannot read the config: {e}") from e
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigUnreadable(f"{path}: not valid TOML: {e}") from e
    data.setdefault("name", path.stem)
    return config_from_dict(data, source=str(path))

