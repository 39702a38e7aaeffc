"""DQ environment suite: Gymnasium environments over robosuite's robomimic tasks.

Importing this package registers the environments; it does not import robosuite (the entry
points are strings, robosuite loads on ``gym.make``)::

    import gymnasium as gym
    import dq_envs  # or: gym.register_envs(dq_envs)

    env = gym.make("DQ/Square-v0")                         # PH horizon, 400 steps
    env = gym.make("DQ/Square-v0", max_episode_steps=500)  # MH-style collection horizon
    env = gym.make("DQ/Square-v0", cameras=("agentview", "robot0_eye_in_hand"), camera_size=84)
    # + agentview_image, robot0_eye_in_hand_image: uint8 (84, 84, 3), offscreen (EGL or OSMesa)

Registered ids: ``DQ/Square-v0`` (robosuite ``NutAssemblySquare``), ``DQ/Lift-v0`` (``Lift``),
``DQ/Can-v0`` (``PickPlaceCan``). All share :class:`dq_envs.robosuite_env.RobosuiteEnv`, which
steps through the fast path of :mod:`dq_envs.fast` (robosuite's dynamics, bit for bit) wherever
the configuration is the supported one, and through robosuite's own ``step`` otherwise.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

import gymnasium as gym

from dq_envs import rendering as _rendering  # noqa: F401  (reads MUJOCO_GL before robosuite can set it)
from dq_envs.config import TASKS, env_id

__all__ = ["TASKS", "ENV_IDS"]

ENV_IDS: tuple[str, ...] = tuple(env_id(name) for name in TASKS)


def _register() -> None:
    for name, task in TASKS.items():
        if env_id(name) in gym.registry:
            continue
        gym.register(
            id=env_id(name),
            entry_point="dq_envs.robosuite_env:RobosuiteEnv",
            kwargs={"task": name},
            max_episode_steps=task.default_horizon,
            disable_env_checker=False,
        )


_register()
