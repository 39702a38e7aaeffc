"""Record real near-miss Square attempts in the simulator (hard negatives for gate 4's success
classifiers), through RecordEpisodes -> RobomimicWriter, as :mod:`benchmarks.attempts` does.

The scripted operators of the suite seldom fail close to the goal (their failed attempts are
mostly fumbled grasps), so the near misses are made: a scripted operator runs as usual until
the moment named below, then the hand departs from the plan and the attempt ends.

* ``beside``: while carrying the nut, once it is 4-9 cm (xy) from the peg, the hand opens and
  rises; the nut falls onto the table beside the peg.
* ``on_peg``: while lowering the nut onto the peg, at a drawn height above the seated one, the
  hand stops and holds (gripper closed) until the attempt ends: the nut is on the peg, not seated.

Each is one episode with the simulator's own success label (False unless physics seated the nut
anyway, which the label then records), demo attribute ``near_miss`` naming the kind.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
from pathlib import Path

import numpy as np

__all__ = ["record_near_misses"]

_HOLD = 30  # steps after departing from the plan


def record_near_misses(path: Path, n: int, seed: int = 0) -> Path:
    """Record ``n`` near misses (kinds alternating, tiers cycling) into a new robomimic file."""
    import gymnasium as gym

    import dq_envs  # noqa: F401
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_envs.operators import SquareExpert, sample_operator
    from dq_envs.operators.square_expert import Phase
    from dq_wrappers import RecordEpisodes

    env = RecordEpisodes(gym.make("DQ/Square-v0", max_episode_steps=500))
    rng = np.random.default_rng(seed)
    tiers = ("better", "okay", "worse")
    try:
        with RobomimicWriter(path, env.env_args) as writer:
            env.sink = writer
            for k in range(n):
                kind = ("beside", "on_peg")[k % 2]
                tier = tiers[(k // 2) % 3]
                meta = {"operator": f"{tier}_near_miss", "tier": tier, "near_miss": kind}
                env.reset(seed=seed * 100_000 + k, options={"episode_metadata": meta})
                rs = getattr(env.unwrapped, "robosuite_env")  # noqa: B009 - the DQ env has it, gym.Env does not
                expert = SquareExpert(rs, sample_operator(tier, 500 + k), np.random.default_rng(seed * 100_000 + k))  # type: ignore[arg-type]
                peg = np.array(rs.sim.data.body_xpos[rs.peg1_body_id][:2])
                release = float(rng.uniform(0.04, 0.09))
                stop_z = float(rng.uniform(0.90, 0.95))
                departed, after, done = False, 0, False
                while not done:
                    nut = np.array(rs.sim.data.body_xpos[rs.obj_body_id[rs.nuts[rs.nut_id].name]])
                    action = expert.act()
                    if not departed:
                        dist = float(np.linalg.norm(nut[:2] - peg))
                        departed = (kind == "beside" and expert.phase is Phase.CARRY and dist < release) or \
                                   (kind == "on_peg" and expert.phase is Phase.LOWER and nut[2] < stop_z)
                    if departed:
                        after += 1
                        action = np.zeros(7)
                        action[2], action[6] = (0.5, -1.0) if kind == "beside" else (0.0, 1.0)
                    _, _, term, trunc, _ = env.step(action)
                    done = term or trunc or after >= _HOLD or (expert.done and not departed)
                env.end_episode()
    finally:
        env.close()
    return path


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    record_near_misses(a.out, a.n, a.seed)
