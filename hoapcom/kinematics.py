"""Per-tick whole-body kinematics: CoM, CoM Jacobian, sole and hand placements and Jacobians.

``Kinematics.update(q, base_position, base_quaternion)`` runs Pinocchio's forward kinematics and
joint Jacobians once; everything a control tick needs is then read from that pass:

- ``com`` (3,) m, world; ``J_com`` (3, n) m/rad, world-aligned;
- ``position(frame)`` (3,), ``rotation(frame)`` (3, 3), ``jacobian(frame)`` (6, n): linear rows
  first, then angular, ``LOCAL_WORLD_ALIGNED`` (world axes, origin at the frame);
- ``J_com_rel(foot)`` = ``J_com - J_foot[:3]`` (docs/method.md 3.4), and the 12-row primary task
  ``primary_task_jacobian()`` = ``[J_C - J_ll; J_C - J_rl; J^w_ll; J^w_rl]``.

Jacobians are with respect to the ``n`` joint angles of the root-fixed tree (the paper's form):
columns 6: of the free-flyer Jacobians. Pass ``floating=True`` to get all ``n + 6`` columns
(base twist in the root's local frame first, Pinocchio's convention).

Importing this module does not import PyBullet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from hoapcom.errors import ConfigurationError, FrameNotFound
from hoapcom.geometry import convex_hull_2d, measured_zmp
from hoapcom.robot import Robot, hoap2_urdf_path, load_hoap2

__all__ = [
    "Kinematics",
    "Robot",
    "load_hoap2",
    "hoap2_urdf_path",
    "measured_zmp",
    "support_polygon",
]

_IDENTITY_QUAT = np.array([0.0, 0.0, 0.0, 1.0])
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def support_polygon(
    robot: Robot, placements: Sequence[tuple[np.ndarray, np.ndarray]]
) -> np.ndarray:
    """Convex hull (K, 2) [m], counter-clockwise, of the sole rectangles at the given placements.

    ``placements`` holds one ``(position (3,), rotation (3, 3))`` per foot, world frame, in the
    order of ``robot.feet``.
    """
    pts = []
    for (p, R), rect in zip(placements, robot.sole_rects, strict=True):
        pts.append(p[None, :2] + (rect.corners() @ R.T)[:, :2])
    return convex_hull_2d(np.vstack(pts))


class Kinematics:
    """Kinematic state of a :class:`~hoapcom.robot.Robot` at one configuration.

    Create one per robot and call :meth:`update` each tick; reading the properties afterwards
    does no further forward kinematics. ``q`` is read-only after an update.
    """

    def __init__(self, robot: Robot, *, floating: bool = False) -> None:
        self.robot = robot
        self.floating = floating
        self.model = robot.model
        self.data = robot.model.createData()
        self._q_full = pin.neutral(robot.model)
        self._col = slice(0, robot.n + 6) if floating else slice(6, robot.n + 6)
        self._q = np.array(robot.standing, dtype=float)
        self._q.setflags(write=False)
        self._J_cache: dict[int, np.ndarray] = {}
        self._updated = False
        self._foot_ids = tuple(robot.frame_id(f) for f in robot.feet)
        self._hand_id = robot.frame_id(robot.hand)
        self._tick_ids = (*self._foot_ids, self._hand_id)

    # -- update ---------------------------------------------------------------------------------
    def update(
        self,
        q: np.ndarray,
        base_position: np.ndarray | None = None,
        base_quaternion: np.ndarray | None = None,
    ) -> Kinematics:
        """Compute kinematics at joint angles ``q`` (n,) rad and root pose (world).

        ``base_position`` (3,) m and ``base_quaternion`` (4,) (x, y, z, w) place the root link in
        the world; both default to the identity, giving quantities in the root (torso) frame.
        """
        qf = self._q_full
        if np.ndim(q) != 1 or np.iscomplexobj(q):  # a scalar would fill every joint
            self.robot.check_q(q)
        try:
            qf[7:] = q
            qf[:3] = 0.0 if base_position is None else base_position
            qf[3:7] = _IDENTITY_QUAT if base_quaternion is None else base_quaternion
        except (ValueError, TypeError):
            self._raise_bad_input(q, base_position, base_quaternion)
        # one finiteness check for the whole vector (NaN/inf propagate through the dot product);
        # a unit quaternion within 2e-3 is accepted and renormalised
        quat = qf[3:7]
        nrm2 = float(quat @ quat)
        sq = float(qf @ qf)  # also catches |q| >= 1e6 (robot.MAX_JOINT_ANGLE) without a pass
        if not math.isfinite(sq) or sq >= 1e12 or abs(nrm2 - 1.0) > 2e-3:
            self._raise_bad_input(q, base_position, base_quaternion)
        if nrm2 != 1.0:
            quat /= math.sqrt(nrm2)
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, qf)  # forward kinematics + joint Jacobians, one pass
        pin.updateFramePlacements(m, d)
        pin.jacobianCenterOfMass(m, d, False)  # uses the pass above; also sets d.com[0]
        self._q = qf[7:].copy()
        self._q.setflags(write=False)
        # What a control tick reads, extracted eagerly (fresh arrays: earlier results stay valid).
        col = self._col
        cache = self._J_cache
        cache.clear()
        cache[-1] = d.Jcom[:, col].copy()
        for fid in self._tick_ids:
            cache[fid] = pin.getFrameJacobian(m, d, fid, _LWA)[:, col]
        self._updated = True
        return self

    def _raise_bad_input(self, q, base_position, base_quaternion) -> None:
        """Raise the ConfigurationError that names what is wrong with an update's input."""
        self.robot.check_q(q)
        if base_position is not None:
            bp = np.asarray(base_position, dtype=float)
            if bp.shape != (3,) or not np.all(np.isfinite(bp)) or np.abs(bp).max() >= 1e5:
                raise ConfigurationError(
                    f"base_position must be a finite (3,) array below 1e5 m, got {bp}"
                )
        bq = np.asarray(base_quaternion, dtype=float)
        raise ConfigurationError(
            f"base_quaternion must be a unit (4,) quaternion (x, y, z, w), got {bq}"
        )

    def _check(self) -> None:
        if not self._updated:
            raise ConfigurationError("Kinematics.update(q) must be called before reading results")

    # -- results --------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Joint angles (n,) rad of the last update (read-only)."""
        return self._q

    @property
    def com(self) -> np.ndarray:
        """Centre of mass (3,) m, world frame."""
        self._check()
        return self.data.com[0].copy()

    @property
    def J_com(self) -> np.ndarray:
        """CoM Jacobian (3, n) m/rad, world-aligned (one fresh array per update: do not modify)."""
        self._check()
        return self._J_cache[-1]

    def _fid(self, frame: str | int) -> int:
        if isinstance(frame, (int, np.integer)):
            if not 0 <= frame < self.model.nframes:
                raise FrameNotFound(
                    f"frame index {frame} out of range: the model has frames 0-"
                    f"{self.model.nframes - 1} (or give the frame's name)"
                )
            return int(frame)
        return self.robot.frame_id(frame)

    def position(self, frame: str | int) -> np.ndarray:
        """Origin (3,) m of ``frame``, world frame."""
        self._check()
        return self.data.oMf[self._fid(frame)].translation.copy()

    def rotation(self, frame: str | int) -> np.ndarray:
        """Orientation (3, 3) of ``frame`` in the world (columns: frame axes)."""
        self._check()
        return self.data.oMf[self._fid(frame)].rotation.copy()

    def placement(self, frame: str | int) -> pin.SE3:
        """Placement of ``frame`` in the world (a copy)."""
        self._check()
        return pin.SE3(self.data.oMf[self._fid(frame)])

    def jacobian(self, frame: str | int) -> np.ndarray:
        """Frame Jacobian (6, n): linear [m/rad] then angular [rad/rad] rows, world-aligned.

        Computed once per update and shared between calls: do not modify it in place.
        """
        self._check()
        fid = self._fid(frame)
        J = self._J_cache.get(fid)
        if J is None:
            J = pin.getFrameJacobian(self.model, self.data, fid, _LWA)[:, self._col]
            self._J_cache[fid] = J
        return J

    def J_com_rel(self, foot: str | int) -> np.ndarray:
        """Jacobian (3, n) of the CoM position relative to ``foot``: ``J_com - J_foot[:3]``."""
        return self.J_com - self.jacobian(foot)[:3]

    def primary_task_jacobian(self) -> np.ndarray:
        """The 12-row CoM-with-feet-fixed task (12, n) of docs/method.md 3.4.

        Rows: CoM relative to the left sole (3), to the right sole (3), angular velocity of the
        left sole (3) and of the right sole (3), all relative to the root, world-aligned.
        """
        Jc = self.J_com
        Jl = self.jacobian(self._foot_ids[0])
        Jr = self.jacobian(self._foot_ids[1])
        out = np.empty((12, Jc.shape[1]))
        np.subtract(Jc, Jl[:3], out=out[0:3])
        np.subtract(Jc, Jr[:3], out=out[3:6])
        out[6:9] = Jl[3:]
        out[9:12] = Jr[3:]
        return out

    def hand_jacobian(self) -> np.ndarray:
        """Linear Jacobian (3, n) m/rad of the punching-hand frame, world-aligned."""
        return self.jacobian(self._hand_id)[:3]

    def feet_placements(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``[(position (3,), rotation (3, 3))]`` of the soles, world frame, left then right."""
        return [(self.position(f), self.rotation(f)) for f in self._foot_ids]

    def support_polygon(self) -> np.ndarray:
        """Support polygon (K, 2) m of both soles at the current configuration, world xy."""
        return support_polygon(self.robot, self.feet_placements())

    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return [f.name for f in self.model.frames]

    def require_frame(self, name: str) -> int:
        """Frame id of ``name`` or :class:`FrameNotFound`."""
        if not self.model.existFrame(name):
            raise FrameNotFound(f"frame {name!r} not in the model")
        return int(self.model.getFrameId(name))

    def __repr__(self) -> str:
        state = "updated" if self._updated else "not updated"
        return f"Kinematics({self.robot!r}, floating={self.floating}, {state})"
