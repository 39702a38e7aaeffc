"""The curation study's checkpoint protocol: the checkpoint is chosen by rollout success on
selection episodes during training (``eval_every`` epochs, the trainer's evaluator), then the
chosen one is rolled out again on fresh episodes and that figure is the one reported. Choosing
and reporting on the same episodes would report the luckiest checkpoint's luck.

:func:`final_evaluation` runs the second part for a finished training run and writes
``selection.json`` in the run folder (atomically): the chosen epoch and checkpoint, the selection
figure (seed, episodes, success with its 95 % Wilson interval, mean stage) and the final one on
``episodes`` episodes of another seed, whose reset seeds are checked to be disjoint from the
selection episodes'.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dq_errors import InvalidArgument
from dq_datasets.atomic import atomic_write_text
from dq_rollouts.evaluate import EvalOptions, episode_seeds, evaluate, wilson_interval

__all__ = ["SELECTION_FILE", "final_evaluation"]

SELECTION_FILE = "selection.json"


def _reset_seeds(seed: int, episodes: int) -> set[int]:
    return {s for i in range(episodes) for s in episode_seeds(seed, i)}


def final_evaluation(run_dir: str | Path, best: dict[str, Any] | None, *, selection_seed: int,
                     options: EvalOptions) -> dict[str, Any]:
    """Roll the run's chosen checkpoint (``run_dir/best.safetensors``; ``best`` the trainer's record
    of it: ``epoch``, ``checkpoint``, ``success_rate``, ``mean_stage``, ``episodes``) out with
    ``options`` and write ``run_dir/selection.json``; returns what it wrote."""
    run = Path(run_dir)
    checkpoint = run / "best.safetensors"
    if best is None or not checkpoint.is_file():
        raise InvalidArgument(f"{run}: no checkpoint was chosen by rollouts during training (evaluate during "
                              "training: the config's train.eval_every > 0)")
    selection_episodes = len(best.get("episodes") or [])
    overlap = _reset_seeds(selection_seed, selection_episodes) & _reset_seeds(options.seed, options.episodes)
    if options.seed == selection_seed or overlap:
        raise InvalidArgument(f"final evaluation seed {options.seed} repeats episodes of the selection seed "
                              f"{selection_seed}: report on episodes the checkpoint was not chosen on")
    final = evaluate(str(checkpoint), options)
    sel_successes = sum(bool(e.get("success")) for e in best.get("episodes") or [])
    doc = {
        "protocol": "best checkpoint by rollout success on the selection episodes, reported on fresh episodes",
        "chosen_epoch": best.get("epoch"),
        "chosen_checkpoint": best.get("checkpoint"),
        "selection": {"seed": int(selection_seed), "episodes": selection_episodes,
                      "success_rate": float(best["success_rate"]),
                      "success_ci95": list(wilson_interval(sel_successes, selection_episodes)),
                      "mean_stage": best.get("mean_stage")},
        "final": {"seed": int(options.seed), "episodes": final.n, "success_rate": final.success_rate,
                  "success_ci95": list(final.ci95), "mean_stage": final.mean_stage,
                  "env_id": final.env_id, "horizon": final.horizon, "wall_s": final.wall_s},
    }
    atomic_write_text(run / SELECTION_FILE, json.dumps(doc, indent=2))
    return doc
