"""Forward kinematics of a serial chain of hinge joints, vectorised over frames with numpy.

A :class:`Chain` is written in MJCF's body convention: each :class:`Link` is a body placed in
its parent body (``pos``, ``quat``) with one hinge joint (``axis`` through ``joint_pos``, both
in the body's own frame). :meth:`Chain.positions` maps joint angles (radians) to the
end-effector point (metres) in the robot base frame for many frames at once, and
:meth:`Chain.mjcf` writes the same chain as an MJCF model so MuJoCo can check it.

The tip is computed from the last link back to the base: the tip point is carried through one
fixed transform and one rotation about the joint axis per link, so each link costs a few array
operations over the frames and no 3x3 products of per-frame matrices.

>>> import numpy as np
>>> arm = Chain(links=(Link("shoulder", (0, 0, 0), (1, 0, 0, 0), (0, 0, 1)),
...                    Link("elbow", (1, 0, 0), (1, 0, 0, 0), (0, 0, 1))),
...             tip_pos=(1, 0, 0), source="toy")
>>> arm.positions(np.array([[0.0, np.pi / 2]])).round(12)
array([[1., 1., 0.]])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dq_errors import InvalidArgument

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def quat_matrix(quat: Quat | np.ndarray) -> np.ndarray:
    """The rotation matrix of a wxyz quaternion, normalised first as MuJoCo does.

    >>> quat_matrix((1, 0, 0, 1)).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    q = np.asarray(quat, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if q.shape != (4,) or not np.isfinite(norm) or norm == 0.0:
        raise InvalidArgument(f"quaternion {tuple(q.ravel().tolist())} is not a finite non-zero wxyz 4-vector")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _axis_frame(axis: Vec3) -> np.ndarray:
    """A rotation whose third column is the unit ``axis`` (the hinge turns about its z)."""
    a = np.asarray(axis, dtype=np.float64)
    norm = float(np.linalg.norm(a))
    if a.shape != (3,) or not np.isfinite(norm) or norm == 0.0:
        raise InvalidArgument(f"hinge axis {tuple(a.ravel().tolist())} is not a finite non-zero 3-vector")
    z = a / norm
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class Link:
    """One hinge joint of a serial chain and the body it moves, in MJCF body convention.

    ``name`` is the joint's name as datasets name it; ``model_joint`` is its name in the source
    model when that differs. ``lower``/``upper`` are the joint's range in radians; ``joint_pos``
    is the point the hinge turns about, in the body's frame (MJCF joint ``pos``).

    >>> Link("wrist_roll", (0, -0.06, 0), (1, 0, 0, 0), (0, 1, 0), lower=-2.8, upper=2.8).upper
    2.8
    """

    name: str
    pos: Vec3
    quat: Quat
    axis: Vec3
    lower: float = -np.pi
    upper: float = np.pi
    joint_pos: Vec3 = (0.0, 0.0, 0.0)
    model_joint: str = ""


@dataclass(frozen=True)
class Chain:
    """A serial chain of hinge :class:`Link` s from the robot base frame to an end-effector point.

    ``base_pos``/``base_quat`` place the first link's parent frame in the robot base frame;
    ``tip_pos``/``tip_quat`` place the end-effector frame in the last link's body frame.

    >>> arm = Chain(links=(Link("pan", (0, 0, 0.1), (1, 0, 0, 0), (0, 0, 1)),), tip_pos=(0.2, 0, 0), source="toy")
    >>> arm.joint_names(), arm.positions(np.zeros((2, 1))).tolist()
    (('pan',), [[0.2, 0.0, 0.1], [0.2, 0.0, 0.1]])
    """

    links: tuple[Link, ...]
    tip_pos: Vec3
    source: str
    tip_quat: Quat = (1.0, 0.0, 0.0, 0.0)
    base_pos: Vec3 = (0.0, 0.0, 0.0)
    base_quat: Quat = (1.0, 0.0, 0.0, 0.0)
    name: str = "chain"
    _plan: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.links:
            raise InvalidArgument(f"chain {self.name!r} has no links")
        for link in self.links:
            if not link.lower <= link.upper:
                raise InvalidArgument(f"joint {link.name!r}: lower {link.lower} > upper {link.upper}")
        # Per link i, in the frame of joint i (origin on the hinge, z along its axis):
        # u_{i-1} = offset_i + rot_i @ Rz(q_i) @ u_i, with frame 0 the robot base frame.
        frames = [_axis_frame(link.axis) for link in self.links]
        rots, offsets = [], []
        outer_rot, outer_pos = quat_matrix(self.base_quat), np.asarray(self.base_pos, dtype=np.float64)
        outer_joint = np.zeros(3)
        for link, frame in zip(self.links, frames):
            body = quat_matrix(link.quat)
            joint = np.asarray(link.joint_pos, dtype=np.float64)
            rots.append(outer_rot @ body @ frame)
            offsets.append(outer_rot @ (np.asarray(link.pos, dtype=np.float64) + body @ joint - outer_joint) + outer_pos)
            outer_rot, outer_pos, outer_joint = frame.T, np.zeros(3), joint
        tip = frames[-1].T @ (np.asarray(self.tip_pos, dtype=np.float64) - outer_joint)
        object.__setattr__(self, "_plan", (np.stack(rots), np.stack(offsets), tip))

    def joint_names(self) -> tuple[str, ...]:
        """The joints' dataset names, in the column order :meth:`positions` takes."""
        return tuple(link.name for link in self.links)

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` joint ranges in radians, each of shape ``(n,)``."""
        return (np.array([link.lower for link in self.links]), np.array([link.upper for link in self.links]))

    def positions(self, q: np.ndarray) -> np.ndarray:
        """End-effector positions ``(T, 3)`` in metres in the base frame for joint angles ``q (T, n)`` in radians.

        A row of ``q`` holding a NaN gives a NaN row.
        """
        q = np.asarray(q, dtype=np.float64)
        n = len(self.links)
        if q.ndim != 2 or q.shape[1] != n:
            raise InvalidArgument(f"{self.name}: joint angles have shape {q.shape}; expected (T, {n}) "
                                  f"for joints {', '.join(self.joint_names())}")
        rots, offsets, tip = self._plan
        qt = np.ascontiguousarray(q.T)
        cos, sin = np.cos(qt), np.sin(qt)
        # The last link: the tip is a constant point, so the rotation needs only its x and y.
        x = cos[-1] * tip[0] - sin[-1] * tip[1]
        y = sin[-1] * tip[0] + cos[-1] * tip[1]
        z: np.ndarray | float = float(tip[2])
        out = np.empty((q.shape[0], 3))
        for i in range(n - 1, -1, -1):
            if i < n - 1:  # turn the point about joint i's z
                x, y = cos[i] * x - sin[i] * y, sin[i] * x + cos[i] * y
            # Elementwise, not a BLAS product: a NaN reaches every coordinate (0 * NaN is NaN), and
            # the sums do not depend on the BLAS kernel.
            r, t = rots[i], offsets[i]
            x, y, z = (r[0, 0] * x + r[0, 1] * y + (r[0, 2] * z + t[0]),
                       r[1, 0] * x + r[1, 1] * y + (r[1, 2] * z + t[1]),
                       r[2, 0] * x + r[2, 1] * y + (r[2, 2] * z + t[2]))
        out[:, 0], out[:, 1], out[:, 2] = x, y, z
        return out

    def mjcf(self) -> str:
        """This chain as an MJCF model: bodies with hinge joints (named as :meth:`joint_names`),
        the base frame as body ``base`` and the end-effector as site ``tip`` in the last body.

        >>> arm = Chain(links=(Link("pan", (0, 0, 0.1), (1, 0, 0, 0), (0, 0, 1)),), tip_pos=(0.2, 0, 0), source="toy")
        >>> '<joint name="pan" type="hinge"' in arm.mjcf()
        True
        """

        def num(values: tuple[float, ...]) -> str:
            return " ".join(repr(float(v)) for v in values)

        lines = [f'<mujoco model="{self.name}">', '  <compiler angle="radian" autolimits="true"/>', "  <worldbody>",
                 '    <body name="base">',
                 f'      <body name="frame0" pos="{num(self.base_pos)}" quat="{num(self.base_quat)}">']
        indent = "      "
        for i, link in enumerate(self.links, start=1):
            indent += "  "
            lines += [f'{indent}<body name="link{i}" pos="{num(link.pos)}" quat="{num(link.quat)}">',
                      f'{indent}  <joint name="{link.name}" type="hinge" pos="{num(link.joint_pos)}" axis="{num(link.axis)}"'
                      f' range="{num((link.lower, link.upper))}"/>',
                      f'{indent}  <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>']
        lines.append(f'{indent}  <site name="tip" pos="{num(self.tip_pos)}" quat="{num(self.tip_quat)}"/>')
        for _ in self.links:
            lines.append(f"{indent}</body>")
            indent = indent[:-2]
        lines += ["      </body>", "    </body>", "  </worldbody>", "</mujoco>", ""]
        return "\n".join(lines)
