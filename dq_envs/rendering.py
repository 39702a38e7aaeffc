"""MuJoCo's offscreen OpenGL backend for camera observations, chosen once per process.

MuJoCo renders offscreen through EGL or OSMesa on Linux, picked by the ``MUJOCO_GL`` environment
variable. The choice has to be made before robosuite builds its render context, and two imports
read the variable early: ``import mujoco`` validates it (an unknown value raises there), and
``import robosuite`` sets it to ``egl`` when it is unset or anything but ``osmesa``/``glx``, and
keeps its own copy (``robosuite.utils.binding_utils._MUJOCO_GL``) that its render context reads.

:func:`select_gl_backend` therefore runs before the env imports robosuite:

* the user's ``MUJOCO_GL`` is used when set: the current value while robosuite is not imported
  yet, else the value it had when ``dq_envs`` was imported (robosuite's import overwrites it);
* otherwise ``egl``, then ``osmesa``, the first that can create an OpenGL context.

Each candidate is tried in a short child process (a failed EGL start leaves PyOpenGL bound to EGL
in the process that tried it, so the fallback could not run there). The choice is written to
``os.environ["MUJOCO_GL"]``, so processes started afterwards (spawned rollout workers) inherit it,
and into robosuite's copy when robosuite is already imported. When no backend works,
:class:`RenderingUnavailable` says what each attempt reported and what to install.

This module imports neither mujoco nor robosuite.
"""

from __future__ import annotations

import os
import subprocess
import sys

from dq_errors import DQError

__all__ = ["RenderingUnavailable", "select_gl_backend", "BACKENDS", "INSTALL_HINT"]

# Tried in this order when MUJOCO_GL is unset.
BACKENDS: tuple[str, ...] = ("egl", "osmesa")
INSTALL_HINT = (
    "install EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or OSMesa "
    "(apt-get install libosmesa6), or set MUJOCO_GL to a backend that works on this machine"
)
# What the user asked for, read when dq_envs is imported (robosuite's import overwrites it).
_USER_MUJOCO_GL: str | None = os.environ.get("MUJOCO_GL") or None
_PROBE = "import mujoco\nctx = mujoco.GLContext(8, 8)\nctx.make_current()\nctx.free()\nprint('ok')\n"
_PROBE_TIMEOUT_S = 60.0
_chosen: str | None = None


class RenderingUnavailable(DQError, RuntimeError):
    """No MuJoCo OpenGL backend can render offscreen here; the message says what to install."""


def _probe(backend: str) -> str | None:
    """Why MuJoCo cannot create an OpenGL context with ``MUJOCO_GL=backend`` (``None``: it can)."""
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                              timeout=_PROBE_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{type(exc).__name__}: {exc}"
    if done.returncode == 0 and done.stdout.strip().endswith("ok"):
        return None
    lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {done.returncode}"


#: Set beside ``MUJOCO_GL`` once a backend passed the check, so processes started from this one
#: (rollout workers) inherit the verdict instead of probing again.
CHECKED_ENV = "DQ_MUJOCO_GL_CHECKED"


def _apply(backend: str) -> None:
    os.environ["MUJOCO_GL"] = backend
    os.environ[CHECKED_ENV] = backend
    binding = sys.modules.get("robosuite.utils.binding_utils")
    if binding is not None:  # robosuite keeps the value it saw on import; its render context reads that
        binding._MUJOCO_GL = backend  # pyright: ignore[reportAttributeAccessIssue]


def select_gl_backend() -> str:
    """Choose, check and set MuJoCo's offscreen backend for this process; return its name.

    Checked once per process tree (a parent's verdict travels to its workers through the
    environment); later calls return the same name. Raises
    :class:`RenderingUnavailable` when the user's ``MUJOCO_GL`` cannot create a context, or, with
    it unset, when none of :data:`BACKENDS` can.
    """
    global _chosen
    if _chosen is not None:
        _apply(_chosen)
        return _chosen
    user = _USER_MUJOCO_GL if "robosuite.utils.binding_utils" in sys.modules else os.environ.get("MUJOCO_GL")
    wanted = (user or "").strip().lower()
    candidates = (wanted,) if wanted else BACKENDS
    if wanted and os.environ.get(CHECKED_ENV) == wanted:  # checked by the process that started this one
        _chosen = wanted
        _apply(wanted)
        return wanted
    failures = []
    for backend in candidates:
        reason = _probe(backend)
        if reason is None:
            _chosen = backend
            _apply(backend)
            return backend
        failures.append(f"MUJOCO_GL={backend}: {reason}")
    asked = f"MUJOCO_GL is set to {user!r}" if wanted else "MUJOCO_GL is unset"
    raise RenderingUnavailable(
        f"camera observations need offscreen OpenGL rendering, and none works ({asked}): "
        + "; ".join(failures) + f". To fix: {INSTALL_HINT}"
    )
