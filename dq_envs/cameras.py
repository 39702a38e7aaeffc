"""Camera observations: which cameras, their size, and the frames rendered from the current state.

Keys and layout follow robomimic's image datasets: ``<camera>_image`` is ``uint8 (H, W, 3)``
and, with depth on, ``<camera>_depth`` is ``float32 (H, W, 1)`` in metres.

Orientation: MuJoCo's ``read_pixels`` returns rows bottom-up, and robosuite's camera observables
pass them on unchanged under its default ``IMAGE_CONVENTION`` ``"opengl"`` (upside down).
robomimic's ``EnvRobosuite.get_observation`` - which ``dataset_states_to_obs`` uses to write
image datasets - flips them (``[::-1]``) into the upright, top row first, order; so do the
frames here, for RGB and depth alike (robomimic also converts depth to metric distances with
robosuite's ``get_real_depth_map``, as done here). The frames are rendered from the raw render
call, so robosuite's ``IMAGE_CONVENTION`` macro does not change them.

Frames are a pure function of the simulator state: :func:`render` is called after
``sim.forward()``, as ``dataset_states_to_obs`` renders after setting each stored state, and
makes the env's own GL context current first, so envs sharing a process do not mix frames.
(robosuite's own ``step`` samples its camera observables inside the last substep, before the
kinematics of the returned state are computed, so its frames lag that state slightly; these
frames are the ones robosuite renders once the returned state is forwarded.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces

from dq_errors import InvalidArgument

__all__ = ["CameraSpec", "render"]


@dataclass(frozen=True)
class CameraSpec:
    """Cameras to render each observation: names, one size for all, and whether depth is added."""

    names: tuple[str, ...]
    height: int
    width: int
    depth: bool = False

    @classmethod
    def parse(cls, cameras: Sequence[str] | str | None, size: int | Sequence[int], depth: bool) -> CameraSpec | None:
        """The spec of the env arguments ``cameras``, ``camera_size`` (int or ``(H, W)``) and
        ``camera_depth``; ``None`` when no camera is asked for."""
        if cameras is None:
            return None
        names = (cameras,) if isinstance(cameras, str) else tuple(cameras)
        if not names:
            return None
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise InvalidArgument(f"cameras {list(names)!r} must be distinct non-empty camera names")
        hw = (size, size) if isinstance(size, (int, np.integer)) else tuple(size)
        if len(hw) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > 0 for v in hw):
            raise InvalidArgument(f"camera_size {size!r} must be a positive int or (height, width) of positive ints")
        return cls(names=names, height=int(hw[0]), width=int(hw[1]), depth=bool(depth))

    def keys(self) -> tuple[str, ...]:
        """The observation keys, per camera ``<camera>_image`` then (with depth) ``<camera>_depth``."""
        out: list[str] = []
        for name in self.names:
            out.append(f"{name}_image")
            if self.depth:
                out.append(f"{name}_depth")
        return tuple(out)

    def spaces(self) -> dict[str, spaces.Box]:
        """The observation spaces of :meth:`keys`."""
        out: dict[str, spaces.Box] = {}
        for name in self.names:
            out[f"{name}_image"] = spaces.Box(0, 255, (self.height, self.width, 3), dtype=np.uint8)
            if self.depth:
                out[f"{name}_depth"] = spaces.Box(0.0, np.inf, (self.height, self.width, 1), dtype=np.float32)
        return out

    def robosuite_kwargs(self) -> dict[str, Any]:
        """The camera entries of robomimic's ``env_kwargs`` for an image dataset of these cameras."""
        return {
            "has_offscreen_renderer": True,
            "use_camera_obs": True,
            "camera_names": list(self.names),
            "camera_heights": self.height,
            "camera_widths": self.width,
            "camera_depths": self.depth,
        }

    def check(self, sim: Any) -> None:
        """:class:`~dq_errors.InvalidArgument` unless every camera is in ``sim``'s model."""
        known = list(sim.model.camera_names)
        missing = [n for n in self.names if n not in known]
        if missing:
            raise InvalidArgument(f"cameras {missing} are not in the model; its cameras: {known}")


def make_current(sim: Any) -> None:
    """Make ``sim``'s offscreen GL context the current one, if it has one.

    robosuite renders into, and frees its MuJoCo render context's GL objects (framebuffers,
    textures) from, whichever context is current. With several envs in one process (a rollout
    worker's) that is the last one used, so call this before rendering and before the sim is
    destroyed (``close``, loading another model): freeing in another env's context deletes that
    env's objects, and its later frames come out wrong.
    """
    context = getattr(sim, "_render_context_offscreen", None)
    if context is not None:
        context.gl_ctx.make_current()


def render(sim: Any, spec: CameraSpec) -> dict[str, np.ndarray]:
    """The frames of ``spec``'s cameras at ``sim``'s current (forwarded) state, upright."""
    from robosuite.utils.camera_utils import get_real_depth_map

    make_current(sim)
    out: dict[str, np.ndarray] = {}
    for name in spec.names:
        if spec.depth:
            rgb, depth = sim.render(camera_name=name, width=spec.width, height=spec.height, depth=True)
            out[f"{name}_image"] = np.ascontiguousarray(rgb[::-1])
            metres = get_real_depth_map(sim, depth[::-1])
            out[f"{name}_depth"] = np.ascontiguousarray(metres[..., None], dtype=np.float32)
        else:
            rgb = sim.render(camera_name=name, width=spec.width, height=spec.height, depth=False)
            out[f"{name}_image"] = np.ascontiguousarray(rgb[::-1])
    return out
