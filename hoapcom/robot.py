"""Robot descriptions: load a humanoid URDF into Pinocchio and name its frames and joint groups.

A :class:`Robot` is immutable once built: it holds the Pinocchio model (always with a free-flyer
root joint, see below), the names of the feet and punching-hand frames, the sole rectangles used
for the support polygon, named joint groups, joint limits and a standing posture.

Why always a free-flyer: Pinocchio ignores the inertia attached to the universe (the URDF root
link of a fixed-base model) in ``centerOfMass``. For a torso-rooted humanoid that drops the torso
(2.46 kg of the HOAP-2's 7.16 kg). The free-flyer model counts it, and its Jacobian columns 6: are
exactly the Jacobians with respect to the joint angles of the root-fixed tree, in world-aligned
axes. See ``docs/robot.md``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from hoapcom.errors import ConfigurationError, FrameNotFound, JointNotFound, ModelError
from hoapcom.inertials import check_inertials

#: Gravity [m/s^2], the one value the controller's models (the pendulum, the ZMP compensation's
#: weight, the capture point) and the simulated world (hoapcom.sim.world) share.
GRAVITY = 9.81

__all__ = [
    "Robot",
    "SoleRect",
    "hoap2_urdf_path",
    "load_hoap2",
    "HOAP2_GROUPS",
    "HOAP2_STANDING",
]


def hoap2_urdf_path() -> Path:
    """Path of the HOAP-2 URDF shipped with the package (source checkout or installed wheel)."""
    try:
        p = Path(str(resources.files("hoapcom.urdf").joinpath("hoap2.urdf")))
        if p.is_file():
            return p
    except ModuleNotFoundError:  # pragma: no cover - broken install
        pass
    p = Path(__file__).resolve().parents[1] / "urdf" / "hoap2.urdf"
    if p.is_file():
        return p
    raise ModelError(
        "hoap2.urdf not found in the installed package nor in the source tree; "
        "reinstall hoapcom (pip install .) or regenerate it with tools/make_hoap2_urdf.py"
    )


@dataclass(frozen=True)
class SoleRect:
    """Sole rectangle in its frame [m]: x in [``x_min``, ``x_max``], y in [``y_min``, ``y_max``]."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise ConfigurationError(f"SoleRect needs x_min < x_max and y_min < y_max, got {self}")

    @classmethod
    def centred(cls, length: float, width: float) -> SoleRect:
        """Rectangle of ``length`` x ``width`` [m] centred on the sole frame origin."""
        return cls(-length / 2, length / 2, -width / 2, width / 2)

    def corners(self) -> np.ndarray:
        """(4, 3) corners in the sole frame [m], counter-clockwise seen from above."""
        return np.array(
            [
                [self.x_min, self.y_min, 0.0],
                [self.x_max, self.y_min, 0.0],
                [self.x_max, self.y_max, 0.0],
                [self.x_min, self.y_max, 0.0],
            ]
        )


@dataclass(frozen=True, eq=False)
class Robot:
    """A humanoid model: Pinocchio free-flyer model plus named frames, joint groups and posture.

    Joint vectors of length ``n`` (``Robot.n``, the actuated joints) follow Pinocchio's joint order,
    ``Robot.joint_names``. Use :meth:`from_urdf` or :func:`load_hoap2` to build one.
    """

    model: pin.Model
    urdf_path: Path
    feet: tuple[str, str]
    hand: str
    sole_rects: tuple[SoleRect, SoleRect]
    joint_names: tuple[str, ...]
    groups: Mapping[str, np.ndarray]
    standing: np.ndarray
    q_min: np.ndarray = field(repr=False)
    q_max: np.ndarray = field(repr=False)
    v_max: np.ndarray = field(repr=False)
    effort_max: np.ndarray = field(repr=False)
    frame_ids: Mapping[str, int] = field(repr=False)

    @property
    def n(self) -> int:
        """Number of actuated (1-DoF) joints."""
        return len(self.joint_names)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        m = self.__dict__.get("_mass")
        if m is None:
            m = float(sum(inertia.mass for inertia in self.model.inertias))
            object.__setattr__(self, "_mass", m)
        return m

    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        *,
        feet: tuple[str, str],
        hand: str,
        sole_rects: tuple[SoleRect, SoleRect] | SoleRect,
        groups: Mapping[str, Sequence[str]] | None = None,
        standing: Mapping[str, float] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
    ) -> Robot:
        """Load a humanoid URDF.

        ``feet`` are the (left, right) sole frame names, ``hand`` the punching-hand frame,
        ``sole_rects`` the sole rectangles in those frames (one for both or one per foot),
        ``groups`` named lists of joint names, ``standing`` joint angles [rad] (others 0).
        Raises :class:`ModelError` for a missing or malformed file, :class:`FrameNotFound` and
        :class:`JointNotFound` for unknown names.
        """
        path = Path(urdf)
        if not path.is_file():
            raise ModelError(
                f"URDF file not found: {path} (check the path; for the HOAP-2 use "
                "hoapcom.robot.hoap2_urdf_path())"
            )
        try:
            tree = ET.parse(path)
        except ET.ParseError as exc:
            raise ModelError(f"malformed URDF {path}: XML parse error: {exc}") from exc
        check_inertials(tree.getroot(), path)
        feet = tuple(feet)  # type: ignore[assignment]
        if len(feet) != 2 or feet[0] == feet[1]:
            raise ModelError(
                f"feet={feet!r}: give the two sole frames (left, right), distinct, e.g. "
                "('l_sole', 'r_sole')"
            )
        if not isinstance(sole_rects, SoleRect) and not (
            isinstance(sole_rects, tuple)
            and len(sole_rects) == 2
            and all(isinstance(r, SoleRect) for r in sole_rects)
        ):
            raise ModelError(
                f"sole_rects={sole_rects!r}: give one SoleRect for both soles or a (left, right) "
                "pair of SoleRect"
            )
        try:
            if package_dirs:
                model = pin.buildModelFromUrdf(
                    str(path), [str(p) for p in package_dirs], pin.JointModelFreeFlyer()
                )
            else:
                model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        except Exception as exc:  # pinocchio raises ValueError/RuntimeError/std::exception
            raise ModelError(f"Pinocchio could not build a model from {path}: {exc}") from exc
        if model.njoints < 3:
            raise ModelError(f"URDF {path} has no movable joints; a humanoid needs many")

        names: list[str] = []
        for j in range(2, model.njoints):  # 0 universe, 1 root free-flyer
            if model.joints[j].nq != 1 or model.joints[j].nv != 1:
                raise ModelError(
                    f"joint {model.names[j]!r} of {path} has nq={model.joints[j].nq}: only "
                    "revolute/prismatic joints are supported below the root"
                )
            names.append(model.names[j])
        frame_ids: dict[str, int] = {}
        for name in (*feet, hand):
            if not model.existFrame(name):
                raise FrameNotFound(
                    f"frame {name!r} not in {path.name}; known frames include "
                    f"{sorted(f.name for f in model.frames)[:40]}"
                )
            frame_ids[name] = model.getFrameId(name)
        index = {nm: i for i, nm in enumerate(names)}
        grp: dict[str, np.ndarray] = {}
        for gname, members in (groups or {}).items():
            idx = []
            for m in members:
                if m not in index:
                    raise JointNotFound(f"group {gname!r}: joint {m!r} not in the model ({names})")
                idx.append(index[m])
            arr = np.array(idx, dtype=np.intp)
            arr.setflags(write=False)
            grp[gname] = arr
        q0 = np.zeros(len(names))
        for jn, val in (standing or {}).items():
            if jn not in index:
                raise JointNotFound(f"standing posture: joint {jn!r} not in the model ({names})")
            q0[index[jn]] = float(val)
        q0.setflags(write=False)

        lo = np.array(model.lowerPositionLimit[7:], dtype=float)
        hi = np.array(model.upperPositionLimit[7:], dtype=float)
        vmax = np.array(model.velocityLimit[6:], dtype=float)
        eff = np.array(model.effortLimit[6:], dtype=float)
        for a in (lo, hi, vmax, eff):
            a.setflags(write=False)
        rects = sole_rects if isinstance(sole_rects, tuple) else (sole_rects, sole_rects)
        return cls(
            model=model,
            urdf_path=path,
            feet=(feet[0], feet[1]),
            hand=hand,
            sole_rects=rects,
            joint_names=tuple(names),
            groups=grp,
            standing=q0,
            q_min=lo,
            q_max=hi,
            v_max=vmax,
            effort_max=eff,
            frame_ids=frame_ids,
        )

    # -- names and indices -------------------------------------------------------------------
    def joint_index(self, name: str) -> int:
        """Index of joint ``name`` in joint vectors of length ``n``."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise JointNotFound(f"joint {name!r} not in the model ({self.joint_names})") from None

    def group(self, name: str) -> np.ndarray:
        """Indices (read-only) of the joints of group ``name``."""
        try:
            return self.groups[name]
        except KeyError:
            raise JointNotFound(
                f"joint group {name!r} not defined; known groups: {sorted(self.groups)}"
            ) from None

    def mask(self, name: str) -> np.ndarray:
        """Boolean (n,) mask of group ``name``."""
        m = np.zeros(self.n, dtype=bool)
        m[self.group(name)] = True
        return m

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``."""
        fid = self.frame_ids.get(name)
        if fid is not None:
            return fid
        if not self.model.existFrame(name):
            raise FrameNotFound(f"frame {name!r} not in {self.urdf_path.name}")
        return int(self.model.getFrameId(name))

    def configuration(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        """Standing posture with some joints overridden by name [rad]; a new (n,) array."""
        q = self.standing.copy()
        for jn, val in (values or {}).items():
            q[self.joint_index(jn)] = float(val)
        return q

    def check_q(self, q: np.ndarray) -> np.ndarray:
        """Validate a joint vector: real, shape (n,), finite and < 1e6 rad, else
        :class:`ConfigurationError`."""
        if np.iscomplexobj(q):
            raise ConfigurationError("configuration is complex: give real joint angles [rad]")
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ConfigurationError(
                f"configuration has shape {q.shape}, expected ({self.n},) joint angles in the "
                f"order of Robot.joint_names"
            )
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise ConfigurationError(f"configuration has non-finite entries at joints {bad}")
        if np.abs(q).max(initial=0.0) >= MAX_JOINT_ANGLE:
            bad = [self.joint_names[i] for i in np.flatnonzero(np.abs(q) >= MAX_JOINT_ANGLE)]
            raise ConfigurationError(
                f"configuration has entries of {MAX_JOINT_ANGLE:g} rad or more at joints {bad}: "
                "joint angles are in radians"
            )
        return q

    def random_configuration(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """Random joint vector inside the limits (shrunk about their midpoints by ``scale``)."""
        mid = 0.5 * (self.q_min + self.q_max)
        half = 0.5 * (self.q_max - self.q_min) * scale
        return mid + half * rng.uniform(-1.0, 1.0, self.n)

    def __repr__(self) -> str:
        return (
            f"Robot({self.urdf_path.name}, n={self.n}, mass={self.mass:.3f} kg, feet={self.feet}, "
            f"hand={self.hand!r}, groups={sorted(self.groups)})"
        )


# --------------------------------------------------------------------------------------------
# HOAP-2
# --------------------------------------------------------------------------------------------
_LEG = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "upper_arm_yaw", "elbow")
HOAP2_GROUPS: dict[str, tuple[str, ...]] = {
    "left_leg": tuple(f"l_{j}" for j in _LEG),
    "right_leg": tuple(f"r_{j}" for j in _LEG),
    "legs": tuple(f"{s}_{j}" for s in "lr" for j in _LEG),
    "left_arm": tuple(f"l_{j}" for j in _ARM),
    "right_arm": tuple(f"r_{j}" for j in _ARM),
    "arms": tuple(f"{s}_{j}" for s in "lr" for j in _ARM),
    "waist": ("waist_pitch",),
}

# Standing posture (docs/method.md 2, choices in docs/robot.md): knees bent like the real robot's
# stance (hip pitch -20 deg, knee +40 deg, ankle pitch -20 deg: the torso stays upright and the
# ankles stay under the hips), left arm hanging down, right arm in a guard: arm forward, elbow
# slightly bent so that the fist tip is at x = 0.21 m in the torso frame (docs/method.md 5, q)
# at the shoulder's height. The two right-arm angles are solved in ``_guard_arm`` and checked by
# tests/test_robot.py.
_KNEE = math.radians(40.0)


def _guard_arm(x_fist: float = 0.21, dz: float = 0.0) -> tuple[float, float]:
    """Right shoulder pitch and elbow [rad] putting the fist tip at torso x, shoulder z + dz."""
    # shoulder->elbow, elbow->fist tip [m]: urdf/hoap2_params.json, derived.geometry
    # (upper_arm_length 0.101; forearm_length 0.1 + hand_tip_beyond_wrist 0.048)
    upper, fore = 0.101, 0.148
    sx, sz = -0.034, 0.0
    tx, tz = x_fist - sx, dz - sz
    d = math.hypot(tx, tz)
    # Elbow flexion is negative (-q flexes): law of cosines.
    c = (d * d - upper * upper - fore * fore) / (2 * upper * fore)
    elbow = -math.acos(max(-1.0, min(1.0, c)))
    # Pitch +q points the arm down (-z); angle of target below horizontal is atan2(-tz, tx).
    below = math.atan2(-tz, tx)
    inner = math.atan2(fore * math.sin(-elbow), upper + fore * math.cos(-elbow))
    # With elbow flexion (negative about +y) the forearm points up relative to the upper arm,
    # so the upper arm must point down by `inner` more than the target direction.
    return below + inner, elbow


_R_SHOULDER, _R_ELBOW = _guard_arm()
HOAP2_STANDING: dict[str, float] = {
    "l_hip_pitch": -_KNEE / 2,
    "l_knee": _KNEE,
    "l_ankle_pitch": -_KNEE / 2,
    "r_hip_pitch": -_KNEE / 2,
    "r_knee": _KNEE,
    "r_ankle_pitch": -_KNEE / 2,
    "l_shoulder_pitch": math.pi / 2,
    "r_shoulder_pitch": _R_SHOULDER,
    "r_elbow": _R_ELBOW,
}
# Sole plate 0.094 x 0.062 m centred on the sole frame (urdf/hoap2_params.json, sole_plate_size).
HOAP2_SOLE = SoleRect.centred(0.094, 0.062)


#: |q| at or above this [rad] is refused: no joint winds that far, and such values overflow
MAX_JOINT_ANGLE = 1e6


def load_hoap2(urdf: str | Path | None = None) -> Robot:
    """The 21-DoF HOAP-2 with its frames (``l_sole``, ``r_sole``, ``r_fist``), groups and stance."""
    return Robot.from_urdf(
        urdf if urdf is not None else hoap2_urdf_path(),
        feet=("l_sole", "r_sole"),
        hand="r_fist",
        sole_rects=HOAP2_SOLE,
        groups=HOAP2_GROUPS,
        standing=HOAP2_STANDING,
    )
