"""Policies by name: :func:`load_policy` turns a spec string into a :class:`Policy`.

Spec forms (strings, so a spec travels to worker processes and into file metadata):

* a registry name: ``random`` (and whatever :func:`register_policy` added);
* ``scripted:expert`` - the noise-free scripted Square expert;
* ``scripted:<tier>-<operator seed>`` - one operator personality
  (:func:`dq_envs.operators.sample_operator`), e.g. ``scripted:okay-17``;
* ``scripted:[<preset>/]<tier>_operator_<k>[@<dataset seed>]`` - the operator of that name in a
  packaged collection preset (:mod:`dq_envs.operators.roster`; default: the first preset with an
  operator of that tier, ``square-mh`` for better/okay/worse, ``square-ph`` for proficient;
  default dataset seed 0), i.e. the same person as in ``dq collect --preset <preset> --seed <s>``;
* ``sb3:[<ALGO>:]PATH.zip`` - a Stable-Baselines3 model;
* any other existing path - a DQ checkpoint (``dq_policies.checkpoint.load_checkpoint_policy``).

>>> load_policy("scripted:expert").policy_id
'scripted:expert'
>>> load_policy("scripted:better_operator_1").profile == load_policy("scripted:square-mh/better_operator_1@0").profile
True
>>> load_policy("nonsense")
Traceback (most recent call last):
...
dq_policies.protocol.PolicyError: unknown policy 'nonsense': not a registry name (random), not scripted:... (scripted:expert, scripted:<tier>-<seed>[-<index>], scripted:[<preset>/]<tier>_operator_<k>[@<seed>]; tiers better, okay, worse, proficient), not sb3:PATH.zip, and no checkpoint file of that name
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dq_policies.adapters import RandomPolicy, SB3Policy, ScriptedOperatorPolicy
from dq_policies.protocol import Policy, PolicyError

__all__ = [
    "check_spec",
    "load_policy",
    "policy_identity",
    "policy_metadata",
    "register_policy",
    "registered_policies",
    "scripted_spec",
]

_REGISTRY: dict[str, Callable[[], Policy]] = {"random": lambda: RandomPolicy()}

_OPERATOR = re.compile(r"^(?:(?P<preset>[\w.-]+)/)?(?P<name>(?P<tier>[a-z]+)_operator_(?P<k>\d+))(?:@(?P<seed>\d+))?$")
_PROFILE = re.compile(r"^(?P<tier>[a-z]+)-(?P<seed>\d+)(?:-(?P<index>\d+))?$")


def register_policy(name: str, factory: Callable[[], Policy], *, overwrite: bool = False) -> None:
    """Make ``load_policy(name)`` return ``factory()``; names may not contain ``:`` or ``/``."""
    if not name or ":" in name or "/" in name:
        raise PolicyError(f"policy name {name!r} must be non-empty, without ':' or '/'")
    if name in _REGISTRY and not overwrite:
        raise PolicyError(f"policy {name!r} is already registered; pass overwrite=True")
    _REGISTRY[name] = factory


def registered_policies() -> list[str]:
    return sorted(_REGISTRY)


def scripted_spec(tier: str, operator_seed: int, index: int | None = None) -> str:
    """The spec of one operator personality (what ``dq collect`` runs): ``scripted:<tier>-<seed>``,
    or ``scripted:<tier>-<seed>-<index>`` for the ``index``-th operator of its tier in a recipe
    (the index picks the operator's style stratum, see :func:`dq_envs.operators.sample_operator`)."""
    head = f"scripted:{tier}-{int(operator_seed)}"
    return head if index is None else f"{head}-{int(index)}"


def _unknown(spec: str) -> PolicyError:
    from dq_envs.operators import TIERS

    return PolicyError(
        f"unknown policy {spec!r}: not a registry name ({', '.join(registered_policies())}), not scripted:... "
        "(scripted:expert, scripted:<tier>-<seed>[-<index>], scripted:[<preset>/]<tier>_operator_<k>[@<seed>]; tiers "
        f"{', '.join(TIERS)}), not sb3:PATH.zip, and no checkpoint file of that name"
    )


def _scripted(spec: str) -> ScriptedOperatorPolicy:
    from dq_envs.operators import EXPERT, TIERS, sample_operator

    body = spec[len("scripted:"):]
    if body == "expert":
        return ScriptedOperatorPolicy(EXPERT, spec)
    m = _PROFILE.match(body)
    if m and m["tier"] in TIERS:
        index = None if m["index"] is None else int(m["index"])
        return ScriptedOperatorPolicy(sample_operator(m["tier"], int(m["seed"]), index), spec)  # type: ignore[arg-type]
    m = _OPERATOR.match(body)
    if m and m["tier"] in TIERS:
        from dq_envs.operators.roster import RecipeNotFound, default_preset, preset_roster, slot_profile

        try:
            preset = m["preset"] or default_preset(m["tier"])
            slots = {s.name: s for s in preset_roster(preset)}
        except RecipeNotFound as exc:
            raise PolicyError(f"{spec}: {exc}") from exc
        if m["name"] not in slots:
            raise PolicyError(f"{spec}: recipe {preset!r} has no {m['name']} (has {sorted(slots)})")
        return ScriptedOperatorPolicy(slot_profile(slots[m["name"]], int(m["seed"] or 0)), spec)
    raise _unknown(spec)


def _sb3_parts(spec: str) -> tuple[str | None, str]:
    body = spec[len("sb3:"):]
    algo, sep, rest = body.partition(":")
    if sep and algo.isalnum() and algo.upper() == algo and not Path(body).exists():
        return algo, rest
    return None, body


def spec_path(spec: str) -> Path | None:
    """The file a spec reads (checkpoint or SB3 zip), or ``None`` for registry and scripted specs."""
    if spec.startswith("scripted:") or spec in _REGISTRY:
        return None
    return Path(_sb3_parts(spec)[1] if spec.startswith("sb3:") else spec)


def policy_identity(spec: str) -> dict[str, Any]:
    """``{"spec", "file", "sha256"}`` of a spec (file fields ``None`` for non-file specs)."""
    path = spec_path(spec)
    if path is None or not path.is_file():
        return {"spec": spec, "file": None, "sha256": None}
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return {"spec": spec, "file": str(path.resolve()), "sha256": digest.hexdigest()}


def check_spec(spec: str) -> None:
    """Refuse a spec that cannot load here, without building the policy when avoidable: unknown
    names and missing files raise :class:`PolicyError` (scripted specs are parsed)."""
    if not isinstance(spec, str) or not spec:
        raise PolicyError(f"policy spec must be a non-empty string, got {spec!r}")
    if spec.startswith("scripted:"):
        _scripted(spec)
        return
    if spec in _REGISTRY:
        return
    path = spec_path(spec)
    if path is not None and not path.is_file():
        if spec.startswith("sb3:"):
            raise PolicyError(f"{spec}: no such file {path}")
        raise _unknown(spec)


def policy_metadata(spec: str) -> dict[str, Any]:
    """What the policy ``spec`` names states about itself (``env_args``, ``rollout_horizon``,
    ...). A DQ checkpoint's metadata is read from its header (no tensor read, no model built);
    other specs are built (scripted operators and registry names cost nothing; an SB3 zip is
    loaded) and their ``metadata`` dict and ``env_args`` / ``rollout_horizon`` attributes taken."""
    check_spec(spec)
    path = spec_path(spec)
    if path is not None and not spec.startswith("sb3:"):
        from dq_policies.checkpoint import read_metadata

        return read_metadata(path)
    policy = load_policy(spec)
    meta = getattr(policy, "metadata", None)
    out: dict[str, Any] = dict(meta) if isinstance(meta, dict) else {}
    for key in ("env_args", "rollout_horizon", "horizon"):
        value = getattr(policy, key, None)
        if value is not None:
            out[key] = value
    return out


def load_policy(spec: str, *, device: str = "cpu") -> Policy:
    """Build the policy ``spec`` names (see the module docstring); :class:`PolicyError` otherwise."""
    if not isinstance(spec, str) or not spec:
        raise PolicyError(f"policy spec must be a non-empty string, got {spec!r}")
    if spec in _REGISTRY:
        policy = _REGISTRY[spec]()
        if not getattr(policy, "policy_id", None):
            policy.policy_id = spec
        return policy
    if spec.startswith("scripted:"):
        return _scripted(spec)
    if spec.startswith("sb3:"):
        algo, path = _sb3_parts(spec)
        return SB3Policy.load(path, algo=algo, device=device)
    if not Path(spec).is_file():
        raise _unknown(spec)
    from dq_policies.checkpoint import load_checkpoint_policy

    return load_checkpoint_policy(spec, device=device)
