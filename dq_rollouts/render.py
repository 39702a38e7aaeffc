"""Camera frames from stored states, for any robomimic dataset of a DQ task (``dq render``).

What robomimic's ``dataset_states_to_obs`` does for images, on the rollout engine: per demo, the
env (rebuilt from the file's ``env_args``, with the cameras on) is set to each stored state
(``reset_to(states[t])``) and the cameras are rendered there; ``next_obs`` frames are those of
``t + 1``, and the last one is rendered after stepping the last action from the last state, as
robomimic's conversion plays the final action. A demo whose ``@model_file`` differs from the
env's current model is loaded from it first.

Each demo is one :class:`~dq_rollouts.jobs.RenderJob`: the worker
(:func:`dq_rollouts.worker.render_demo`, with :func:`dq_rollouts.frames.frames_at`) opens the
source read-only by path (nothing big crosses processes on the way in) and returns the frames; the driver writes them
in demo order through :class:`~dq_datasets.hdf5.frames.FramesWriter` (each demo copied bit for
bit with the frames added, moved into ``/data`` only once complete). Frames are a pure function
of the stored states, so the file is the same for any worker count or backend, and a rerun of the
same command continues an interrupted file after its finished demos.

``env_args`` of the output: the source's, with robomimic's camera entries in ``env_kwargs``
(``has_offscreen_renderer``, ``use_camera_obs``, ``camera_names``, ``camera_heights``,
``camera_widths``, ``camera_depths``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from dq_datasets.schema import DatasetError, MissingFieldError
from dq_envs.cameras import CameraSpec
from dq_errors import InvalidArgument
from dq_rollouts.jobs import EnvSpec, RenderJob, RenderResult, check_positive

__all__ = ["RenderError", "RenderOptions", "RenderSummary", "parse_cameras", "render_dataset"]


class RenderError(DatasetError):
    """A demo could not be rendered from its stored states (the message names file and demo)."""


def parse_cameras(text: str | tuple[str, ...]) -> tuple[str, ...]:
    """``"agentview,robot0_eye_in_hand"`` -> ``("agentview", "robot0_eye_in_hand")``."""
    names = tuple(n.strip() for n in text.split(",")) if isinstance(text, str) else tuple(text)
    if not names or any(not n for n in names) or len(set(names)) != len(names):
        raise InvalidArgument(f"cameras {text!r}: give distinct camera names, comma-separated (agentview,robot0_eye_in_hand)")
    return names


@dataclass(frozen=True, kw_only=True)
class RenderOptions:
    """Which cameras at which (square) ``size``, which demos (``mask``: a filter key of the
    source; ``demos``: names; neither: all), where (``workers`` local processes, or ``ray``) and
    ``frames_per_chunk`` (HDF5 chunking of the frame arrays)."""

    cameras: tuple[str, ...]
    size: int = 84
    mask: str | None = None
    demos: tuple[str, ...] | None = None
    workers: int = 1
    ray: str | None = None
    frames_per_chunk: int = 1

    def __post_init__(self) -> None:
        parse_cameras(self.cameras)
        check_positive("size", self.size)
        check_positive("workers", self.workers)
        check_positive("frames_per_chunk", self.frames_per_chunk)
        if self.mask is not None and self.demos is not None:
            raise InvalidArgument("give a filter key or a list of demos, not both")

    def spec(self) -> CameraSpec:
        spec = CameraSpec.parse(self.cameras, self.size, False)
        assert spec is not None  # parse_cameras refused an empty list
        return spec


@dataclass
class RenderSummary:
    path: str
    demos: int = 0
    resumed: int = 0
    frames: int = 0
    wall_s: float = 0.0


def _plan(source: Path, options: RenderOptions) -> tuple[list[str], dict[str, Any], str]:
    """The demos to render, the source's env_args and its identity; typed errors for bad input."""
    from dq_datasets.protocol import open_reader

    with open_reader(source) as r:
        env_args = r.env_args
        if env_args is None:
            raise MissingFieldError(str(source), "-", "@env_args", "the file records no env (robomimic env_args), "
                                    "so the env to render in cannot be rebuilt")
        if options.mask is not None:
            demos = r.mask(options.mask)
        elif options.demos is not None:
            have = set(r.demos())
            unknown = [d for d in options.demos if d not in have]
            if unknown:
                raise InvalidArgument(f"{source}: no demos {unknown[:5]}; it has {r.demos()[:5]}...")
            demos = list(dict.fromkeys(options.demos))
        else:
            demos = r.demos()
        if not demos:
            raise InvalidArgument(f"{source}: nothing to render (no demos{'' if options.mask is None else ' in filter key ' + repr(options.mask)})")
        for d in demos:
            if not r.has(d, "states"):
                raise MissingFieldError(str(source), d, "states", "not in this demo: frames are rendered from the stored states")
            if r.shape(d, "states")[0] != r.num_samples(d):
                raise RenderError(f"{source}: demo {d}: {r.shape(d, 'states')[0]} states for {r.num_samples(d)} actions")
        return demos, env_args, r.identity()


def render_dataset(source: str | Path, out: str | Path, options: RenderOptions,
                   progress: Callable[[int, int], None] | None = None) -> RenderSummary:
    """Write (or continue) ``out``: the chosen demos of ``source`` with ``options``' camera frames."""
    from dq_datasets.hdf5.frames import FramesWriter
    from dq_rollouts.backends import make_backend, running
    from dq_rollouts.engine import Stream, run_streams
    from dq_rollouts.worker import make_env

    t0 = time.perf_counter()
    source, out = Path(source), Path(out)
    spec = options.spec()
    demos, env_args, identity = _plan(source, options)
    env = replace(EnvSpec.from_env_args(env_args, None), cameras=spec.names, camera_size=options.size)
    make_env(env)  # unknown cameras, a missing GL backend: refused here, before any worker starts
    kwargs = dict(env_args.get("env_kwargs") or {})
    new_args = {**env_args, "env_kwargs": {**kwargs, **spec.robosuite_kwargs()}}
    recipe = {"source": identity, "cameras": list(spec.names), "size": options.size, "version": 1}
    summary = RenderSummary(str(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    with FramesWriter(out, source, demos, env_args=new_args, recipe=recipe,
                      frames_per_chunk=options.frames_per_chunk) as writer:
        summary.resumed = len(writer.done)
        done = set(writer.done)
        todo = [d for d in demos if d not in done]
        path = str(source.resolve())

        def on_result(_: Stream, res: RenderResult) -> None:
            if res.error is not None:
                raise RenderError(f"{source}: demo {res.job.demo}: cannot render it from its states ({res.error})")
            writer.add_demo(res.job.demo, res.frames)
            summary.frames += res.steps
            if progress is not None:
                progress(len(writer.done), len(demos))

        if progress is not None:
            progress(len(writer.done), len(demos))
        if todo:
            stream = Stream("render", lambda i: RenderJob(env, path, todo[i]), len(todo))
            with running(make_backend(options.workers, options.ray)) as backend:
                run_streams([stream], backend, on_result)
        writer.finish()
        summary.demos = len(writer.done)
    summary.wall_s = time.perf_counter() - t0
    return summary
