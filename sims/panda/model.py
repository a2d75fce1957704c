"""The 7-DOF Franka Emika Panda in MuJoCo, torque controlled at 1 kHz, and its run loop.

What is here
------------
- :func:`load_panda` builds a :class:`PandaModel`: the built-in MJCF (``assets/panda.xml``,
  Franka's DH kinematics and Gaz et al.'s identified inertias, primitive geometry), a local
  MJCF path, or MuJoCo Menagerie's Panda when a fetcher for it is importable. Whatever the
  source, the compiled model has seven torque motors on the seven arm hinges, Franka's
  torque limits, gravity compensation, a hidden obstacle and a "hold" constraint per joint.
- :class:`PandaSim` steps it: noisy joint sensors, torque clipping with time-at-limit
  accounting, external forces on a link, a temporary hold at a displaced pose, an obstacle
  switched on and off.
- :func:`run` drives a controller with the one-tick protocol of the paper's experiments and
  returns the trajectory as a dict of arrays. :class:`Experiment` describes what to run.

Gravity compensation (the choice)
---------------------------------
Franka's torque interface adds the gravity torque g(q) (and a friction model) on the robot
side; the user commands only the torque on top, and the +-87/12 N m limits apply to that
command. We reproduce this with MuJoCo's body ``gravcomp="1"`` on every body (MuJoCo >= 3),
set on the spec at load time for any source. MuJoCo then applies, at every physics step, the
exact anti-gravity force on each body as a passive force (``qfrc_gravcomp``, not routed
through the actuators, so not clipped by their limits). This is exact at every substep and
costs nothing extra, whereas subtracting the gravity part of ``qfrc_bias`` by hand would need
a second pass (an ``mj_rne`` with zero velocity) per step and would lag by one substep.
Friction is not compensated because the model has none beyond a small viscous damping.

Timing
------
The controller runs at 1 kHz (``CONTROL_DT`` = 1 ms). The physics timestep must divide 1 ms;
a loaded file whose timestep does not is set to 1 ms. Sensors are sampled once per tick.

The tick (same protocol as the 2-DOF runs): at t_k = k h the true state (q_k, q'_k) is
recorded, the sensors are read, y = (q_k, q'_k) + noise; the disturbance script acts
(forces, hold, obstacle); ``u_k = controller.step(y_q, y_dq, goal(t_k), goal_velocity(t_k))``;
the command is clipped to the torque limits and held over the next 1 ms of physics.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

__all__ = [
    "BUILTIN_XML",
    "CONTROL_DT",
    "JOINT_RANGES",
    "TORQUE_LIMITS",
    "TRACKING_BASE_POSE",
    "PandaModel",
    "PandaModelError",
    "load_panda",
]

BUILTIN_XML = Path(__file__).with_name("assets") / "panda.xml"
CONTROL_DT = 1e-3
N_JOINTS = 7
#: Franka's published joint torque limits [N m].
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Franka's published joint position limits [rad], one row (low, high) per joint.
JOINT_RANGES = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
#: The base pose of the paper's tracking experiment [rad].
TRACKING_BASE_POSE = np.array([0.5, 0.1, 0.0, -1.501, 0.0, 1.8675, 0.0])

OBSTACLE_BODY = "fgai_obstacle"
OBSTACLE_GEOM = "fgai_obstacle_geom"
OBSTACLE_RGBA = np.array([0.85, 0.33, 0.2, 1.0])
HOLD_PREFIX = "fgai_hold_"
#: Constraint time constant of the hold [s]: stiff (about 2 mm of give per N m on the
#: heavy joints) yet well resolved at the 1 ms timestep.
HOLD_TIMECONST = 0.01


class PandaModelError(ValueError):
    """A model file that cannot be a 7-joint torque-controlled Panda, or a missing source."""


@dataclass(frozen=True, eq=False)
class PandaModel:
    """A compiled Panda with the metadata the simulator needs.

    ``model`` is the compiled ``mujoco.MjModel`` (each :class:`PandaSim` works on its own copy,
    so one PandaModel can feed many simulations). Joint order is the kinematic order of the
    seven arm hinges; ``qpos_adr``/``dof_adr``/``actuator_ids`` index MuJoCo's arrays in that
    order and ``body_ids[i]`` is the link moved by joint i+1 (link i+1).
    """

    model: mujoco.MjModel
    source: str
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    joint_ids: np.ndarray
    body_ids: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    torque_limits: np.ndarray
    joint_ranges: np.ndarray
    obstacle_body: int
    obstacle_mocap: int
    obstacle_geom: int
    hold_eq_ids: np.ndarray
    n_substeps: int
    replaced_actuators: tuple[str, ...] = ()
    added_actuators: tuple[str, ...] = ()
    #: True when the obstacle is the only thing the arm can touch, so contact detection can be
    #: switched off while the obstacle is disabled (the built-in model; a saving of ~20 %).
    contacts_only_with_obstacle: bool = False
    notes: tuple[str, ...] = field(default=())

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def link_body(self, link: int | str) -> int:
        """Body id of a link given as 1..7 (the link moved by that joint) or a body name."""
        if isinstance(link, (int, np.integer)):
            if not 1 <= int(link) <= self.n_joints:
                raise ValueError(
                    f"link index {link} out of range: use 1..{self.n_joints} (the link joint i moves)"
                )
            return int(self.body_ids[int(link) - 1])
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, str(link))
        if bid < 0:
            raise ValueError(f"no body named {link!r} in {self.source}; links: {', '.join(self.body_names)}")
        return bid

    def __repr__(self) -> str:
        return (
            f"PandaModel(source={self.source!r}, joints={list(self.joint_names)}, "
            f"torque_limits={self.torque_limits.tolist()}, timestep={self.timestep}, "
            f"n_substeps={self.n_substeps})"
        )


# --------------------------------------------------------------------------- loading


def load_panda(
    model: str | os.PathLike = "builtin",
    *,
    torque_limits: float | np.ndarray | None = None,
    armature: float | np.ndarray | None = None,
    damping: float | np.ndarray | None = None,
    timestep: float | None = None,
) -> PandaModel:
    """Load a torque-controlled Panda.

    ``model``: ``"builtin"`` (``assets/panda.xml``), a path to an MJCF file, or
    ``"menagerie"`` (MuJoCo Menagerie's ``franka_emika_panda``, found through the
    ``MUJOCO_MENAGERIE_PATH`` environment variable pointing at a local clone, or through the
    ``mujoco-menagerie`` or the ``robot_descriptions`` package, whichever is installed, or
    ``MUJOCO_MENAGERIE_PATH``; no other download is attempted).

    For a file, position servos (``general``/``position`` actuators with a bias) on the arm
    joints are replaced by plain torque motors (gain 1, no bias, no dynamics) and joints
    without an actuator get one; every motor's ctrlrange and forcerange become the torque
    limits. Optional overrides: ``torque_limits`` [7] (default Franka's 87/12 N m),
    ``armature`` and ``damping`` (scalar or [7]) of the arm joints, ``timestep``.
    """
    limits = (
        TORQUE_LIMITS
        if torque_limits is None
        else np.broadcast_to(np.asarray(torque_limits, float), (N_JOINTS,))
    )
    if isinstance(model, (str, os.PathLike)) and str(model) == "builtin":
        key = (tuple(limits.tolist()), _hashable(armature), _hashable(damping), timestep)
        return _load_builtin_cached(*key)
    if isinstance(model, str) and model == "menagerie":
        path = _menagerie_path()
    else:
        path = Path(model)
        if not path.is_file():
            raise PandaModelError(
                f"no MJCF file at {path}; use load_panda('builtin') or a path to an existing file"
            )
    return _load_file(path, limits, armature, damping, timestep, builtin=False)


def _hashable(x):
    if x is None:
        return None
    return tuple(np.broadcast_to(np.asarray(x, float), (N_JOINTS,)).tolist())


@lru_cache(maxsize=8)
def _load_builtin_cached(limits, armature, damping, timestep):
    return _load_file(BUILTIN_XML, np.array(limits), armature, damping, timestep, builtin=True)


def _menagerie_path() -> Path:
    hint = (
        "use load_panda('builtin') (the built-in model) or load_panda('/path/to/panda.xml') with a local "
        "copy of the file (e.g. MuJoCo Menagerie's franka_emika_panda/panda.xml)"
    )
    env = os.environ.get("MUJOCO_MENAGERIE_PATH")
    if env:
        for name in ("panda.xml", "panda_nohand.xml"):
            p = Path(env) / "franka_emika_panda" / name
            if p.is_file():
                return p
        raise PandaModelError(f"MUJOCO_MENAGERIE_PATH={env} has no franka_emika_panda/panda.xml; {hint}")
    if importlib.util.find_spec("mujoco_menagerie") is not None:
        return _from_mujoco_menagerie(hint)
    if importlib.util.find_spec("robot_descriptions") is None:
        raise PandaModelError(
            "the Menagerie Panda needs the 'mujoco-menagerie' or 'robot_descriptions' package "
            "(neither is installed) or MUJOCO_MENAGERIE_PATH pointing at a local mujoco_menagerie "
            f"clone; {hint}"
        )
    try:  # robot_descriptions clones the Menagerie on first use: fails without network
        mod = importlib.import_module("robot_descriptions.panda_mj_description")
        return Path(mod.MJCF_PATH)
    except Exception as exc:  # noqa: BLE001 - any fetch failure ends in the same advice
        raise PandaModelError(
            f"could not fetch the Menagerie Panda through robot_descriptions "
            f"({type(exc).__name__}: {exc}); offline? {hint}"
        ) from exc


def _from_mujoco_menagerie(hint: str) -> Path:
    """The Panda MJCF through DeepMind's mujoco-menagerie package (downloads it on first use)."""
    try:
        menagerie = importlib.import_module("mujoco_menagerie")
        return Path(menagerie.get("franka_emika_panda").xml("panda"))
    except Exception as exc:  # noqa: BLE001 - any fetch failure ends in the same advice
        raise PandaModelError(
            f"could not fetch the Menagerie Panda through mujoco-menagerie ({type(exc).__name__}: {exc}); "
            f"offline? {hint}"
        ) from exc


def _load_file(
    path: Path,
    limits: np.ndarray,
    armature: float | np.ndarray | None,
    damping: float | np.ndarray | None,
    timestep: float | None,
    builtin: bool,
) -> PandaModel:
    """Parse ``path``, make it a torque-controlled Panda (in this order: motors, joint overrides,
    gravity compensation, timestep, obstacle and holds), compile it and read its indices."""
    spec = _parse(path)
    hinges = _arm_hinges(spec, path)
    names = [j.name for j in hinges]
    notes: list[str] = []
    replaced, added = _install_motors(spec, names, limits, notes)
    _override_joints(hinges, armature, damping)
    for body in spec.bodies:  # gravity compensation on every body (see the module docstring)
        if body.name != "world":
            body.gravcomp = 1.0
    n_sub = _fit_timestep(spec, timestep, notes)
    _add_obstacle_and_holds(spec, names)
    try:
        m = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise PandaModelError(f"{path}: compiling the torque-controlled model failed: {exc}") from exc
    return _panda_model(
        m,
        names,
        limits,
        source="builtin" if builtin else str(path),
        n_substeps=n_sub,
        replaced_actuators=tuple(replaced),
        added_actuators=tuple(added),
        contacts_only_with_obstacle=builtin,
        notes=tuple(notes),
    )


def _parse(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001
        raise PandaModelError(f"{path}: MuJoCo could not parse the file: {exc}") from exc


def _arm_hinges(spec: mujoco.MjSpec, path: Path) -> list:
    """The seven hinges of the arm, named (``joint1``.. where the file leaves them unnamed)."""
    hinges = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    free = [j for j in spec.joints if j.type in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL)]
    if len(hinges) != N_JOINTS or free:
        found = ", ".join(f"{j.name or '<unnamed>'}" for j in hinges) or "none"
        extra = f" and {len(free)} free/ball joint(s)" if free else ""
        raise PandaModelError(
            f"{path}: expected the 7 hinge joints of a Panda arm, found {len(hinges)} hinge joint(s) "
            f"({found}){extra}. Use load_panda('builtin') or an MJCF with exactly one 7-hinge arm (slide "
            "joints such as gripper fingers are allowed)."
        )
    for i, j in enumerate(hinges):
        if not j.name:
            j.name = f"joint{i + 1}"
    return hinges


def _install_motors(
    spec: mujoco.MjSpec, names: list[str], limits: np.ndarray, notes: list[str]
) -> tuple[list[str], list[str]]:
    """One plain torque motor per arm joint: the first actuator on it converted, any others
    removed, a new one where there is none. Returns the replaced servos' and the added motors' names."""
    replaced, added = [], []
    by_joint: dict[str, list] = {n: [] for n in names}
    for act in list(spec.actuators):
        if act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.target in by_joint:
            by_joint[act.target].append(act)
    for i, name in enumerate(names):
        acts = by_joint[name]
        for extra_act in acts[1:]:  # one motor per joint: the control vector maps 1:1 to joints
            notes.append(f"removed extra actuator {extra_act.name!r} on {name}")
            spec.delete(extra_act)
        if acts:
            act = acts[0]
            if _is_servo(act):
                replaced.append(act.name or f"actuator on {name}")
        else:
            act = spec.add_actuator(name=f"fgai_motor{i + 1}", trntype=mujoco.mjtTrn.mjTRN_JOINT, target=name)
            added.append(act.name)
        _make_motor(act, float(limits[i]))
        if not act.name:
            act.name = f"motor{i + 1}"
    return replaced, added


def _is_servo(act: mujoco.MjsActuator) -> bool:
    """Anything but a unit-gain, bias-free, dynamics-free motor (e.g. a position servo)."""
    return (
        act.biastype != mujoco.mjtBias.mjBIAS_NONE
        or act.gaintype != mujoco.mjtGain.mjGAIN_FIXED
        or act.gainprm[0] != 1.0
        or act.dyntype != mujoco.mjtDyn.mjDYN_NONE
        or act.gear[0] != 1.0
    )


def _override_joints(
    hinges: list, armature: float | np.ndarray | None, damping: float | np.ndarray | None
) -> None:
    """Set the arm joints' armature and damping where given (scalar or [7])."""
    for i, j in enumerate(hinges):
        if armature is not None:
            j.armature = float(np.broadcast_to(armature, (N_JOINTS,))[i])
        if damping is not None:
            value = float(np.broadcast_to(damping, (N_JOINTS,))[i])
            if np.ndim(j.damping):  # MuJoCo 4: [linear, higher-order terms]
                coef = np.zeros_like(np.asarray(j.damping))
                coef[0] = value
                j.damping = coef
            else:
                j.damping = value


def _fit_timestep(spec: mujoco.MjSpec, timestep: float | None, notes: list[str]) -> int:
    """Apply ``timestep`` if given; the physics step must divide the 1 ms control period, else
    it becomes 1 ms. Returns the physics steps per control tick."""
    if timestep is not None:
        spec.option.timestep = float(timestep)
    ts = float(spec.option.timestep)
    ratio = CONTROL_DT / ts
    if ts > CONTROL_DT or abs(ratio - round(ratio)) > 1e-9:
        notes.append(f"timestep {ts} does not divide 1 ms; set to 1 ms")
        spec.option.timestep = CONTROL_DT
        ts = CONTROL_DT
    return int(round(CONTROL_DT / ts))


def _add_obstacle_and_holds(spec: mujoco.MjSpec, names: list[str]) -> None:
    """A hidden obstacle (a mocap box, colliding with nothing until enabled) and one inactive
    hold constraint (a joint equality) per arm joint."""
    ob = spec.worldbody.add_body(name=OBSTACLE_BODY, mocap=True, pos=[0.0, 0.0, -10.0])
    ob.add_geom(
        name=OBSTACLE_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.05, 0.05, 0.2],
        contype=0,
        conaffinity=0,
        rgba=[*OBSTACLE_RGBA[:3], 0.0],
        solref=[0.004, 1.0],
        group=0,
    )
    for name in names:
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT,
            name=HOLD_PREFIX + name,
            name1=name,
            active=False,
            solref=[HOLD_TIMECONST, 1.0],
        )


def _panda_model(m: mujoco.MjModel, names: list[str], limits: np.ndarray, **metadata: Any) -> PandaModel:
    """The compiled model with its joints, links, motors, obstacle and holds indexed in the arm's
    kinematic order; ``metadata``: the remaining PandaModel fields."""
    jid = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names])
    order = np.argsort(m.jnt_qposadr[jid])  # kinematic order
    jid = jid[order]
    names = [names[i] for i in order]
    limits = np.asarray(limits, float)[order]
    body_ids = m.jnt_bodyid[jid].copy()
    obody = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBSTACLE_BODY)
    return PandaModel(
        model=m,
        joint_names=tuple(names),
        body_names=tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in body_ids),
        joint_ids=jid,
        body_ids=body_ids,
        qpos_adr=m.jnt_qposadr[jid].copy(),
        dof_adr=m.jnt_dofadr[jid].copy(),
        actuator_ids=np.array([_actuator_of(m, j) for j in jid]),
        torque_limits=np.asarray(limits, float).copy(),
        joint_ranges=np.where(m.jnt_limited[jid, None].astype(bool), m.jnt_range[jid], [[-np.inf, np.inf]]),
        obstacle_body=obody,
        obstacle_mocap=int(m.body_mocapid[obody]),
        obstacle_geom=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, OBSTACLE_GEOM),
        hold_eq_ids=np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, HOLD_PREFIX + n) for n in names]
        ),
        **metadata,
    )


def _make_motor(act, limit: float) -> None:
    """Turn an actuator into a plain torque motor: force = ctrl, |ctrl| <= limit."""
    act.dyntype = mujoco.mjtDyn.mjDYN_NONE
    act.dynprm = np.zeros_like(np.asarray(act.dynprm))
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    gain = np.zeros_like(np.asarray(act.gainprm))
    gain[0] = 1.0
    act.gainprm = gain
    act.biastype = mujoco.mjtBias.mjBIAS_NONE
    act.biasprm = np.zeros_like(np.asarray(act.biasprm))
    gear = np.zeros(6)
    gear[0] = 1.0
    act.gear = gear
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-limit, limit]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-limit, limit]
    for attr in ("damping", "armature"):  # actuator-level passive terms of newer MuJoCo: none on a motor
        if hasattr(act, attr):
            val = getattr(act, attr)
            setattr(act, attr, np.zeros_like(np.asarray(val)) if np.ndim(val) else 0.0)


def _actuator_of(m: mujoco.MjModel, joint_id: int) -> int:
    for a in range(m.nu):
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == joint_id:
            return a
    raise PandaModelError(f"no actuator on joint {joint_id}")  # cannot happen after _load_file
