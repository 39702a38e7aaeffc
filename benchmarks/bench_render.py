"""Camera frames from stored states: ``dq render`` against robomimic's ``dataset_states_to_obs``
loop and against bare ``mujoco.Renderer``, same demos, cameras and size, interleaved in one run.

    .venv/bin/python benchmarks/bench_render.py --file square_ph.hdf5 --demos 3 --cameras agentview,robot0_eye_in_hand --size 84 --rounds 3

* ``dq render``: :func:`dq_rollouts.render.render_dataset` with one worker, end to end (env built
  from the file, every state set and rendered, the output HDF5 written and closed).
* ``robomimic loop``: what ``dataset_states_to_obs`` runs per demo through robomimic's
  ``EnvRobosuite.reset_to`` (``reset_from_xml_string`` of the demo's model, then for every state
  ``set_state_from_flattened`` + ``forward`` + ``_get_observations(force_update=True)`` and the
  vertical flip of each image), on a raw ``robosuite.make`` env with the same camera settings,
  frames kept in memory (nothing written). robomimic 0.3.0 itself cannot run here: its robosuite
  env module imports ``mujoco_py``, which robosuite 1.5 no longer uses.
* ``bare renderer``: ``mujoco.Renderer.update_scene`` + ``render`` per camera at each state, on
  the same model (the state set by ``mj_setState``-equivalent ``set_state_from_flattened`` +
  ``forward``): the limit of this machine's rasteriser.

Also splits one frame of ``dq render`` into its parts (state set + forward, low-dimensional
observation, the camera renders) to say what dominates. Prints frames/s per core (one process)
and the ratios of the run, with the machine and the load.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import interleaved_rounds, machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--file", type=Path, required=True)
    ap.add_argument("--demos", type=int, default=3, help="first N demos")
    ap.add_argument("--cameras", default="agentview,robot0_eye_in_hand")
    ap.add_argument("--size", type=int, default=84)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()

    from dq_envs.rendering import select_gl_backend

    backend = select_gl_backend()
    import gymnasium as gym
    import mujoco
    import robosuite

    import dq_envs  # noqa: F401
    from dq_datasets.protocol import open_reader
    from dq_rollouts.render import RenderOptions, parse_cameras, render_dataset

    cams = parse_cameras(a.cameras)
    reader = open_reader(a.file)
    demos = reader.demos()[: a.demos]
    states = {d: reader.array(d, "states") for d in demos}
    models = {d: reader.model_file(d) for d in demos}
    n_frames = sum(len(s) for s in states.values()) * len(cams)

    dq_env: Any = gym.make("DQ/Square-v0", cameras=cams, camera_size=a.size).unwrapped
    raw: Any = robosuite.make(**dq_env.env_metadata()["env_kwargs"])
    raw.reset()
    tmp = Path(tempfile.mkdtemp(prefix="bench_render_"))

    def dq_render() -> int:
        out = tmp / "frames.hdf5"
        out.unlink(missing_ok=True)
        s = render_dataset(a.file, out, RenderOptions(cameras=cams, size=a.size, demos=tuple(demos)))
        return s.frames if s.frames else n_frames

    def robomimic_loop() -> int:
        n = 0
        for d in demos:
            model = models[d]
            if model is not None:
                raw.reset()
                raw.reset_from_xml_string(raw.edit_model_xml(model))
                raw.sim.reset()
            for s in states[d]:
                raw.sim.set_state_from_flattened(s)
                raw.sim.forward()
                obs = raw._get_observations(force_update=True)
                for c in cams:
                    np.ascontiguousarray(obs[f"{c}_image"][::-1])
                    n += 1
        return n

    renderer = mujoco.Renderer(raw.sim.model._model, a.size, a.size)

    def bare() -> int:
        n = 0
        for d in demos:
            for s in states[d]:
                raw.sim.set_state_from_flattened(s)
                raw.sim.forward()
                for c in cams:
                    renderer.update_scene(raw.sim.data._data, camera=c)
                    renderer.render()
                    n += 1
        return n

    load0 = os.getloadavg()[0]
    rounds = interleaved_rounds({"dq render": dq_render, "robomimic loop": robomimic_loop, "bare renderer": bare},
                                a.rounds)
    load1 = os.getloadavg()[0]
    rate = {k: sum(n for n, _ in r) / sum(dt for _, dt in r) for k, r in rounds.items()}
    ratio = {k: float(np.median([n1 / dt1 / (n0 / dt0) for (n1, dt1), (n0, dt0) in zip(r, rounds["robomimic loop"])]))
             for k, r in rounds.items()}

    # one frame of dq render, in parts (the env's reset_to = state set + forward + observation)
    parts = {"set state + forward": 0.0, "low-dim observation": 0.0, "camera renders": 0.0, "reset_to (all)": 0.0}
    from dq_envs import cameras as cam_mod

    spec = dq_env.cameras
    seq = [s for d in demos for s in states[d]]
    t = time.perf_counter()
    for s in seq:
        dq_env.reset_to(s)
    parts["reset_to (all)"] = (time.perf_counter() - t) / len(seq)
    t = time.perf_counter()
    for s in seq:
        dq_env.sim.set_state_from_flattened(s)
        dq_env.sim.forward()
    parts["set state + forward"] = (time.perf_counter() - t) / len(seq)
    if spec is not None:
        t = time.perf_counter()
        for _ in seq:
            cam_mod.render(dq_env.sim, spec)
        parts["camera renders"] = (time.perf_counter() - t) / len(seq)
    parts["low-dim observation"] = max(0.0, parts["reset_to (all)"] - parts["set state + forward"] - parts["camera renders"])

    print(f"machine: {machine()}; MUJOCO_GL={backend}; load {load0:.1f} -> {load1:.1f}")
    print(f"data: {a.file.name}, {len(demos)} demos, {len(seq)} states, cameras {','.join(cams)} at {a.size}x{a.size}, "
          f"{a.rounds} interleaved rounds, one process")
    for k in rounds:
        print(f"  {k:15s} {rate[k]:7.1f} frames/s   x{ratio[k]:.2f} of robomimic's loop (median of rounds)")
    print(f"one state of dq render (ms, {len(cams)} camera(s)):")
    for k, v in parts.items():
        print(f"  {k:22s} {v * 1e3:7.2f}")


if __name__ == "__main__":
    main()
