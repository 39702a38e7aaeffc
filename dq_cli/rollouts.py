"""``dq evaluate`` and ``dq augment``: policies rolled out by the rollout engine (:mod:`dq_rollouts`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from dq_cli.progress import progress_columns
from dq_envs.config import DEFAULT_ENV_ID

_COLUMNS = progress_columns("{task.fields[note]}")


def evaluate(
    policy: str = typer.Argument(..., help="policy: checkpoint path, scripted:expert, scripted:<operator>, sb3:PATH.zip, random"),
    episodes: int = typer.Option(50, min=1, help="evaluation episodes"),
    seed: int = typer.Option(0, help="evaluation seed: episode i's reset and policy seeds derive from it"),
    workers: int = typer.Option(1, min=1, help="local worker processes"),
    envs_per_worker: int = typer.Option(1, min=1, help="episodes each worker steps in lock step, one batched policy "
                                        "call per step (learned policies; scripted operators run one at a time)"),
    ray: str = typer.Option(None, "--ray", help="run episodes as Ray tasks: 'auto' or a cluster address"),
    env: str = typer.Option(None, "--env", help=f"env id (default: from the checkpoint's env_args, else {DEFAULT_ENV_ID})"),
    horizon: int = typer.Option(None, min=1, help="steps per episode (default: the checkpoint's, else the env's registered horizon)"),
    sigma: float = typer.Option(0.0, help="action noise on the non-gripper action columns while evaluating (0: none)"),
    record: Path = typer.Option(None, "--record", help="also write every rollout to this new HDF5 file"),
    json_out: Path = typer.Option(None, "--json", help="write the results (per episode too) as JSON here"),
) -> None:
    """Roll a policy out for seeded episodes: success rate (95 % Wilson interval), mean rubric stage, lengths."""
    from dq_rollouts import EvalOptions
    from dq_rollouts import evaluate as run_evaluate

    console = Console()
    opts = EvalOptions(episodes=episodes, seed=seed, workers=workers, env_id=env, horizon=horizon,
                       record=record, sigma=sigma, ray=ray, envs_per_worker=envs_per_worker)
    with Progress(*_COLUMNS, console=console) as bar:
        task = bar.add_task("episodes", total=episodes, note="")
        result = run_evaluate(policy, opts, progress=lambda done, total: bar.update(task, completed=done))
    out = result.to_dict()
    lo, hi = out["success_ci95"]
    console.print(f"[bold]{policy}[/] on {result.env_id} (horizon {result.horizon}, seed {seed}): "
                  f"success {result.successes}/{result.n} = {result.success_rate:.0%} "
                  f"(95 % Wilson {lo:.0%}-{hi:.0%}), mean stage {result.mean_stage:.2f}, "
                  f"mean length {out['mean_length']:.0f}, {result.wall_s:.1f} s")
    if result.failures:
        console.print(f"{len(result.failures)} episode(s) failed by the policy: "
                      + "; ".join(f"#{i}: {why}" for i, why in list(result.failures.items())[:5]))
    if record is not None:
        console.print(f"rollouts written to {record}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        from dq_datasets.atomic import atomic_write_text

        atomic_write_text(json_out, json.dumps(out, indent=2))
        console.print(f"results: {json_out}")


def augment(
    policy: list[str] = typer.Option(..., "--policy", help="a policy spec; repeat for several (episodes split evenly)"),
    sigma: str = typer.Option("0.05", help="noise std on dims 0-5; a comma list makes a sweep (0.02,0.05,0.08,0.10)"),
    episodes: int = typer.Option(300, min=1, help="successful rollouts to keep per sigma, split evenly across policies"),
    out: Path = typer.Option(..., help="output HDF5 file (rerun the same command to continue it)"),
    seed: int = typer.Option(0, help="augmentation seed"),
    workers: int = typer.Option(1, min=1, help="local worker processes"),
    ray: str = typer.Option(None, "--ray", help="run rollouts as Ray tasks: 'auto' or a cluster address"),
    env: str = typer.Option(None, "--env", help=f"env id (default: the policy's env_args, else {DEFAULT_ENV_ID})"),
    horizon: int = typer.Option(None, min=1, help="steps per rollout (default: the policy's, else the env's registered horizon)"),
    max_attempts_factor: int = typer.Option(20, min=1, help="give up on a policy after this many attempts per wanted episode"),
) -> None:
    """Noisy-rollout augmentation (the curation study sec. 3.3): noisy execution, clean labels, successes kept."""
    from dq_rollouts.augment import AugmentOptions, parse_sigmas
    from dq_rollouts.augment import augment as run_augment

    console = Console()
    opts = AugmentOptions(policies=tuple(policy), sigmas=parse_sigmas(sigma), episodes=episodes, seed=seed,
                          workers=workers, ray=ray, env_id=env, horizon=horizon,
                          max_attempts_factor=max_attempts_factor)
    with Progress(*_COLUMNS, console=console) as bar:
        task = bar.add_task("rollouts kept", total=episodes * len(opts.sigmas), note="")

        def update(kept: int, attempts: int) -> None:
            bar.update(task, completed=kept, note=f"success {kept / max(attempts, 1):.0%}")

        summary = run_augment(out, opts, progress=update)
    table = Table("policy", "sigma", "kept", "attempts", "success", "filter key")
    for part in summary.parts:
        table.add_row(part.policy, f"{part.sigma:g}", str(part.kept), str(part.attempts),
                      f"{part.success_rate:.0%}", part.key)
    console.print(table)
    console.print(f"{summary.kept} rollouts in {out} ({summary.resumed} were already there); {summary.wall_s:.1f} s")
