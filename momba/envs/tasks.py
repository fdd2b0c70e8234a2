"""The paper's seven MuJoCo tasks: model edits, observations, rewards, termination, reset noise.

Every formula of SPEC §3 lives here exactly once.  The functions work on *batched* numpy arrays
(leading axis ``N``) so that the single environment (:mod:`momba.envs.mujoco_env`, ``N = 1``) and
the batched environment (:mod:`momba.envs.batched`) share one implementation and give bit-identical
numbers.

Conventions (SPEC §3, and where SPEC is silent, Gymnasium's MuJoCo API):

* A *fields* dict maps an ``mujoco.MjData`` attribute name to an array of shape ``(N, *shape)``,
  gathered from N ``MjData`` objects after ``mj_step`` (plus ``mj_rnePostConstraint`` when a task
  reads ``cfrc_ext``), or after ``mj_forward`` at reset.  Constant ``mujoco.MjModel`` arrays that a
  task reads (``TaskSpec.model_fields``) are added to the same dict *unbatched*.
* Positions are in metres, angles in radians, velocities in m/s (or rad/s), time in seconds.
  ``dt = frame_skip * model.opt.timestep`` is the duration of one environment step.
* ``vx`` is the root-x displacement over the step divided by ``dt``.  For Ant the root is the
  ``torso`` body's position ``xpos`` as ``mj_step`` leaves it, which is one substep behind
  ``qpos`` (MuJoCo's derived kinematic quantities after ``mj_step`` belong to the start of the
  last substep): the convention of the paper's environment and of Gymnasium's own Ant
  (``get_body_com("torso")``).  For Humanoid it is the mass-weighted centre of mass of all bodies
  computed from ``xipos``, by the same convention (Gymnasium's ``mass_center``).
* Sums over actuators or bodies are accumulated column by column in a fixed order, so a row's
  result never depends on the batch size ``N`` (numpy's reductions may reorder additions).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium.envs.mujoco
import mujoco
import numpy as np

Fields = dict[str, np.ndarray]
"""Named arrays: batched MjData fields of shape ``(N, ...)`` and unbatched MjModel constants."""

ASSET_DIR = os.path.join(os.path.dirname(gymnasium.envs.mujoco.__file__), "assets")
"""Folder of the model files bundled with the installed Gymnasium package."""


def asset_path(xml_file: str) -> str:
    """Return the absolute path of one of Gymnasium's bundled MuJoCo model files.

    Args:
        xml_file: File name inside ``gymnasium/envs/mujoco/assets``, e.g. ``"hopper.xml"``.

    Returns:
        The absolute path (the file is read, never copied).

    """
    return os.path.join(ASSET_DIR, xml_file)


# ----------------------------------------------------------------------------------------------
# Small vectorised helpers (order-fixed so that results do not depend on the batch size).
# ----------------------------------------------------------------------------------------------


def sum_of_squares(x: np.ndarray) -> np.ndarray:
    """Row-wise sum of squares accumulated in a fixed column order.

    Args:
        x: Array of shape ``(N, k)`` (e.g. clipped actions in actuator control units).

    Returns:
        Array of shape ``(N,)``, float64: ``sum_j x[:, j] ** 2``.

    """
    x = np.asarray(x, dtype=np.float64)
    total = x[:, 0] * x[:, 0]
    for j in range(1, x.shape[1]):
        total = total + x[:, j] * x[:, j]
    return total


def mass_weighted_com(xipos: np.ndarray, body_mass: np.ndarray) -> np.ndarray:
    """Mass-weighted centre of mass of all bodies, accumulated in a fixed body order.

    Args:
        xipos: Body centres of mass in world coordinates, shape ``(N, nbody, 3)``, metres.
        body_mass: Body masses, shape ``(nbody,)``, kilograms.

    Returns:
        Centre of mass of the whole model, shape ``(N, 3)``, metres.

    """
    total = xipos[:, 0, :] * body_mass[0]
    for b in range(1, xipos.shape[1]):
        total = total + xipos[:, b, :] * body_mass[b]
    return total / body_mass.sum()


def _velocity(after: np.ndarray, before: np.ndarray, dt: float) -> np.ndarray:
    """Finite-difference velocity ``(after - before) / dt`` (metres → m/s), shape of inputs."""
    return (after - before) / dt


def _stack_rewards(*columns: np.ndarray) -> np.ndarray:
    """Stack ``d`` arrays of shape ``(N,)`` into the ``(N, d)`` float32 reward matrix."""
    return np.stack(columns, axis=1).astype(np.float32)


# ----------------------------------------------------------------------------------------------
# Model edits (MjSpec, applied at load time to Gymnasium's own model files).
# ----------------------------------------------------------------------------------------------


def _set_motor_gears(spec: mujoco.MjSpec, gears: Sequence[float]) -> None:
    """Set the first gear component of every actuator, in actuator order."""
    if len(spec.actuators) != len(gears):
        raise RuntimeError(f"expected {len(gears)} actuators, model has {len(spec.actuators)}")
    for actuator, gear in zip(spec.actuators, gears, strict=True):
        new_gear = np.zeros(6)
        new_gear[0] = gear
        actuator.gear = new_gear


def _set_ctrlranges(spec: mujoco.MjSpec, bounds: Sequence[float]) -> None:
    """Set symmetric control ranges ``[-b, b]`` (and ctrllimited) for every actuator, in order."""
    if len(spec.actuators) != len(bounds):
        raise RuntimeError(f"expected {len(bounds)} actuators, model has {len(spec.actuators)}")
    for actuator, bound in zip(spec.actuators, bounds, strict=True):
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = [-bound, bound]


def _set_default_joint_damping(spec: mujoco.MjSpec, damping: float) -> None:
    """Change the ``<default><joint damping>`` of the main default class.

    MjSpec copies default values into each element when the file is parsed, so changing the
    default afterwards does not reach existing joints.  The default-class semantics are reproduced
    by also updating every joint of the main class that carries the old default value; joints
    that set their own damping in the file (the root joints, damping 0) keep it.  A test checks
    the result against the same edit made on the XML text.
    """
    default = spec.default.joint
    old = float(default.damping[0])
    for joint in spec.joints:
        if joint.classname.name == spec.default.name and float(joint.damping[0]) == old:
            joint.damping = [damping, *joint.damping[1:]]
    default.damping = [damping, *default.damping[1:]]


def _set_default_geom_density(spec: mujoco.MjSpec, density: float) -> None:
    """Change the ``<default><geom density>`` of the main default class (see joint damping)."""
    default = spec.default.geom
    old = float(default.density)
    for geom in spec.geoms:
        if geom.classname.name == spec.default.name and float(geom.density) == old:
            geom.density = density
    default.density = density


def _unlimit_joints(spec: mujoco.MjSpec) -> None:
    """Make every joint unlimited and drop its range."""
    for joint in spec.joints:
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.range = [0.0, 0.0]
    spec.default.joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE


def _edit_ant(spec: mujoco.MjSpec) -> None:
    # SPEC §3 Ant: "ant.xml with every motor gear 100"
    _set_motor_gears(spec, [100.0] * len(spec.actuators))


def _edit_none(spec: mujoco.MjSpec) -> None:
    # SPEC §3 HalfCheetah "half_cheetah.xml as is", Humanoid "humanoid.xml as is"
    del spec


def _edit_hopper(spec: mujoco.MjSpec) -> None:
    # SPEC §3 Hopper: "joint default damping 40"
    _set_default_joint_damping(spec, 40.0)
    # SPEC §3 Hopper: "joints unlimited (no ranges)"
    _unlimit_joints(spec)
    # SPEC §3 Hopper: "motors ctrlrange ±2, ±2, ±4"
    _set_ctrlranges(spec, [2.0, 2.0, 4.0])
    # SPEC §3 Hopper: "gear 200, 200, 300"
    _set_motor_gears(spec, [200.0, 200.0, 300.0])


def _edit_swimmer(spec: mujoco.MjSpec) -> None:
    # SPEC §3 Swimmer: "swimmer.xml with motor gear 300"
    _set_motor_gears(spec, [300.0] * len(spec.actuators))


def _edit_walker2d(spec: mujoco.MjSpec) -> None:
    # SPEC §3 Walker2d: "walker2d_v5.xml; joint default damping 3.0"
    _set_default_joint_damping(spec, 3.0)
    # SPEC §3 Walker2d: "geom default density 1500"
    _set_default_geom_density(spec, 1500.0)


# ----------------------------------------------------------------------------------------------
# Observations.
# ----------------------------------------------------------------------------------------------


def _obs_qpos2_qvel(f: Fields) -> np.ndarray:
    # SPEC §3 Ant / Swimmer obs: "qpos[2:] ++ qvel"
    return np.concatenate([f["qpos"][:, 2:], f["qvel"]], axis=1)


def _obs_qpos1_qvel(f: Fields) -> np.ndarray:
    # SPEC §3 HalfCheetah obs: "qpos[1:] ++ qvel"
    return np.concatenate([f["qpos"][:, 1:], f["qvel"]], axis=1)


def _obs_qpos1_clipped_qvel(f: Fields) -> np.ndarray:
    # SPEC §3 Hopper / Walker2d obs: "qpos[1:] ++ clip(qvel, ±10)"
    return np.concatenate([f["qpos"][:, 1:], np.clip(f["qvel"], -10.0, 10.0)], axis=1)


def _obs_humanoid(f: Fields) -> np.ndarray:
    # SPEC §3 Humanoid obs: "qpos[2:] ++ qvel ++ cinert ++ cvel ++ qfrc_actuator ++ cfrc_ext (376)"
    n = f["qpos"].shape[0]
    return np.concatenate(
        [
            f["qpos"][:, 2:],
            f["qvel"],
            f["cinert"].reshape(n, -1),
            f["cvel"].reshape(n, -1),
            f["qfrc_actuator"],
            f["cfrc_ext"].reshape(n, -1),
        ],
        axis=1,
    )


# ----------------------------------------------------------------------------------------------
# Rewards: reward(before, after, action_clipped (N, act_dim), dt) -> (N, d) float32.
# ----------------------------------------------------------------------------------------------


#: Body index of ``torso`` in ant.xml (index 0 is the world body); a test checks it by name.
ANT_TORSO = 1


def _reward_ant(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    # SPEC §3: "vx ... (Ant: the torso body's position data.body("torso").xpos as MuJoCo leaves
    # it after mj_step, one substep behind qpos)"
    vx = _velocity(after["xpos"][:, ANT_TORSO, 0], before["xpos"][:, ANT_TORSO, 0], dt)
    vy = _velocity(after["xpos"][:, ANT_TORSO, 1], before["xpos"][:, ANT_TORSO, 1], dt)
    # SPEC §3 Ant: "C = 1 − 0.5Σa²"
    c = 1.0 - 0.5 * sum_of_squares(action)
    # SPEC §3 Ant: "vx + C, vy + C"
    return _stack_rewards(vx + c, vy + c)


def _reward_half_cheetah(
    before: Fields, after: Fields, action: np.ndarray, dt: float
) -> np.ndarray:
    vx = _velocity(after["qpos"][:, 0], before["qpos"][:, 0], dt)
    # SPEC §3 HalfCheetah: "min(vx, 4) + 1, 4 − Σa² + 1"
    return _stack_rewards(np.minimum(vx, 4.0) + 1.0, 4.0 - sum_of_squares(action) + 1.0)


def _reward_hopper(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    vx = _velocity(after["qpos"][:, 0], before["qpos"][:, 0], dt)
    # SPEC §3: "z₀ is the initial root height" (reset keeps qpos[1] == qpos0[1] exactly)
    z0 = after["qpos0"][1]
    z = after["qpos"][:, 1]
    # SPEC §3 Hopper: "C = 1 − 2e-4Σa²"
    c = 1.0 - 2e-4 * sum_of_squares(action)
    # SPEC §3 Hopper: "1.5vx + C, 12(z − z₀) + C"
    return _stack_rewards(1.5 * vx + c, 12.0 * (z - z0) + c)


def _reward_hopper3(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    vx = _velocity(after["qpos"][:, 0], before["qpos"][:, 0], dt)
    z0 = after["qpos0"][1]
    z = after["qpos"][:, 1]
    # SPEC §3 Hopper-3obj: "1.5vx + 1, 12(z − z₀) + 1, 4 − Σa² + 1"
    return _stack_rewards(1.5 * vx + 1.0, 12.0 * (z - z0) + 1.0, 4.0 - sum_of_squares(action) + 1.0)


def _reward_swimmer(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    vx = _velocity(after["qpos"][:, 0], before["qpos"][:, 0], dt)
    # SPEC §3 Swimmer: "vx, 0.3 − 0.15Σa²"
    return _stack_rewards(vx, 0.3 - 0.15 * sum_of_squares(action))


def _reward_walker2d(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    vx = _velocity(after["qpos"][:, 0], before["qpos"][:, 0], dt)
    # SPEC §3 Walker2d: "vx + 1, 4 − Σa² + 1"
    return _stack_rewards(vx + 1.0, 4.0 - sum_of_squares(action) + 1.0)


def _reward_humanoid(before: Fields, after: Fields, action: np.ndarray, dt: float) -> np.ndarray:
    # SPEC §3: "vx ... (Humanoid: mass-weighted centre of mass)"
    mass = after["body_mass"]
    com_after = mass_weighted_com(after["xipos"], mass)[:, 0]
    com_before = mass_weighted_com(before["xipos"], mass)[:, 0]
    vx = _velocity(com_after, com_before, dt)
    # SPEC §3 Humanoid: "1.25vx_com + 3, 3 − 4Σctrl² + 3" (ctrl = the clipped action)
    return _stack_rewards(1.25 * vx + 3.0, 3.0 - 4.0 * sum_of_squares(action) + 3.0)


# ----------------------------------------------------------------------------------------------
# Termination: terminated(after) -> (N,) bool.
# ----------------------------------------------------------------------------------------------


def _never_terminates(f: Fields) -> np.ndarray:
    # SPEC §3 HalfCheetah / Swimmer: "never"
    return np.zeros(f["qpos"].shape[0], dtype=bool)


def _terminated_ant(f: Fields) -> np.ndarray:
    qpos, qvel = f["qpos"], f["qvel"]
    # SPEC §3 Ant: "state not finite"
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    # SPEC §3 Ant: "torso z ∉ [0.2, 1.0]" (torso z == qpos[2])
    z = qpos[:, 2]
    return ~(finite & (z >= 0.2) & (z <= 1.0))


def _terminated_hopper(f: Fields) -> np.ndarray:
    qpos, qvel = f["qpos"], f["qvel"]
    # SPEC §3 Hopper: "any of state_vector()[2:] ∉ (−100, 100)", state_vector = qpos ++ qvel
    state = np.concatenate([qpos[:, 2:], qvel], axis=1)
    state_ok = ((state > -100.0) & (state < 100.0)).all(axis=1)
    # SPEC §3 Hopper: "z ≤ 0.7" (z = qpos[1])
    z_ok = qpos[:, 1] > 0.7
    # SPEC §3 Hopper: "torso angle ∉ (−0.2, 0.2)" (angle = qpos[2])
    angle = qpos[:, 2]
    angle_ok = (angle > -0.2) & (angle < 0.2)
    return ~(state_ok & z_ok & angle_ok)


def _terminated_walker2d(f: Fields) -> np.ndarray:
    z, angle = f["qpos"][:, 1], f["qpos"][:, 2]
    # SPEC §3 Walker2d: "not (0.8 < z < 2 and −1 < angle < 1)"
    return ~((z > 0.8) & (z < 2.0) & (angle > -1.0) & (angle < 1.0))


def _terminated_humanoid(f: Fields) -> np.ndarray:
    z = f["qpos"][:, 2]
    # SPEC §3 Humanoid: "z ∉ [1, 2]" (written so that a NaN height also terminates)
    return ~((z >= 1.0) & (z <= 2.0))


# ----------------------------------------------------------------------------------------------
# Reset noise: reset_noise(rng, init_qpos (nq,), init_qvel (nv,)) -> (qpos, qvel).
# ----------------------------------------------------------------------------------------------


def _noise_uniform_normal(
    rng: np.random.Generator, init_qpos: np.ndarray, init_qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # SPEC §3 reset noise (Ant, HalfCheetah): "qpos + U(±1e-3) and qvel + 1e-3·N(0,1)"
    qpos = init_qpos + rng.uniform(low=-1e-3, high=1e-3, size=init_qpos.shape[0])
    qvel = init_qvel + 1e-3 * rng.standard_normal(init_qvel.shape[0])
    return qpos, qvel


def _noise_uniform(
    rng: np.random.Generator, init_qpos: np.ndarray, init_qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # SPEC §3 reset noise (Walker2d, Swimmer): "qpos and qvel + U(±1e-3)"
    qpos = init_qpos + rng.uniform(low=-1e-3, high=1e-3, size=init_qpos.shape[0])
    qvel = init_qvel + rng.uniform(low=-1e-3, high=1e-3, size=init_qvel.shape[0])
    return qpos, qvel


def _noise_hopper(
    rng: np.random.Generator, init_qpos: np.ndarray, init_qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    qpos, qvel = _noise_uniform(rng, init_qpos, init_qvel)
    # SPEC §3 reset noise: "Hopper keeps z exactly z₀"
    qpos[1] = init_qpos[1]
    return qpos, qvel


def _noise_humanoid(
    rng: np.random.Generator, init_qpos: np.ndarray, init_qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # SPEC §3 reset noise (Humanoid): "U(±1e-2)" on qpos and qvel
    qpos = init_qpos + rng.uniform(low=-1e-2, high=1e-2, size=init_qpos.shape[0])
    qvel = init_qvel + rng.uniform(low=-1e-2, high=1e-2, size=init_qvel.shape[0])
    return qpos, qvel


# ----------------------------------------------------------------------------------------------
# The task specification.
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskSpec:
    """Everything that defines one of the paper's tasks (SPEC §3 table).

    Attributes:
        name: Task name (``"Ant"``, ``"HalfCheetah"``, ``"Hopper"``, ``"Hopper3"``, ``"Swimmer"``,
            ``"Walker2d"``, ``"Humanoid"``).
        xml_file: Gymnasium's bundled model file the task edits.
        edit: Function applying SPEC's edits to the parsed ``mujoco.MjSpec`` in place.
        frame_skip: MuJoCo substeps per environment step.
        max_episode_steps: Episode length in environment steps (time-limit truncation).
        obs_dim: Observation length.
        act_dim: Number of actuators.
        reward_dim: Number of objectives ``d``.
        action_bound: Expected symmetric action bounds per actuator (SPEC), or ``None`` to take
            them from the model's ctrlrange (Humanoid).  Checked against the compiled model.
        fields: ``MjData`` attribute names the formulas read.
        model_fields: Constant ``MjModel`` attribute names the formulas read.
        objective_names: Short names of the ``d`` objectives (used for ``info``).
        observation: ``fields -> (N, obs_dim)`` float64.
        reward: ``(before, after, action_clipped (N, act_dim), dt [s]) -> (N, d)`` float32.
        terminated: ``fields -> (N,)`` bool.
        reset_noise: ``(rng, init_qpos (nq,), init_qvel (nv,)) -> (qpos, qvel)``.

    """

    name: str
    xml_file: str
    edit: Callable[[mujoco.MjSpec], None]
    frame_skip: int
    max_episode_steps: int
    obs_dim: int
    act_dim: int
    reward_dim: int
    action_bound: tuple[float, ...] | None
    fields: tuple[str, ...]
    model_fields: tuple[str, ...]
    objective_names: tuple[str, ...]
    observation: Callable[[Fields], np.ndarray]
    reward: Callable[[Fields, Fields, np.ndarray, float], np.ndarray]
    terminated: Callable[[Fields], np.ndarray]
    reset_noise: Callable[
        [np.random.Generator, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]
    ]

    @property
    def needs_rne_post_constraint(self) -> bool:
        """Whether ``mj_rnePostConstraint`` must run after stepping (the task reads cfrc_ext)."""
        return "cfrc_ext" in self.fields

    def build_model(self) -> mujoco.MjModel:
        """Load Gymnasium's model file, apply SPEC's edits with ``MjSpec`` and compile.

        A ``settotalmass`` compiler attribute (half_cheetah.xml) is applied after compiling with
        ``mj_setTotalmass`` + ``mj_setConst``, MuJoCo's recommended replacement for the deprecated
        attribute; the compiled arrays are bit-identical to compiling the file directly.

        Returns:
            The compiled model.

        Raises:
            RuntimeError: If the compiled model's actuator count or control ranges disagree with
                the SPEC table.

        """
        spec = mujoco.MjSpec.from_file(asset_path(self.xml_file))
        self.edit(spec)
        total_mass = float(spec.compiler.settotalmass)
        spec.compiler.settotalmass = -1.0
        model = spec.compile()
        if total_mass > 0:
            mujoco.mj_setTotalmass(model, total_mass)
            mujoco.mj_setConst(model, mujoco.MjData(model))
        self._check_model(model)
        return model

    def _check_model(self, model: mujoco.MjModel) -> None:
        if model.nu != self.act_dim:
            raise RuntimeError(f"{self.name}: model has {model.nu} actuators, SPEC {self.act_dim}")
        if not np.all(model.actuator_ctrllimited):
            raise RuntimeError(f"{self.name}: every actuator must be ctrl-limited")
        if self.action_bound is not None:
            expected = np.array(self.action_bound, dtype=np.float64)
            if not np.array_equal(model.actuator_ctrlrange[:, 1], expected) or not np.array_equal(
                model.actuator_ctrlrange[:, 0], -expected
            ):
                raise RuntimeError(
                    f"{self.name}: ctrlrange {model.actuator_ctrlrange.tolist()} != ±{expected}"
                )

    def dt(self, model: mujoco.MjModel) -> float:
        """Duration of one environment step, ``frame_skip * model.opt.timestep`` (seconds)."""
        return self.frame_skip * float(model.opt.timestep)

    @staticmethod
    def action_bounds(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """Return the action bounds from the compiled model's ``actuator_ctrlrange``.

        Returns:
            ``(low, high)``, each float64 of shape ``(act_dim,)``, in control units.

        """
        low = np.array(model.actuator_ctrlrange[:, 0], dtype=np.float64)
        high = np.array(model.actuator_ctrlrange[:, 1], dtype=np.float64)
        return low, high

    def model_constants(self, model: mujoco.MjModel) -> Fields:
        """Return copies of the constant ``MjModel`` arrays of ``model_fields`` (unbatched)."""
        return {
            name: np.array(getattr(model, name), dtype=np.float64) for name in self.model_fields
        }


_BODY = ("forward", "energy")

TASKS: dict[str, TaskSpec] = {
    "Ant": TaskSpec(
        name="Ant",
        xml_file="ant.xml",
        edit=_edit_ant,
        frame_skip=5,
        max_episode_steps=500,
        obs_dim=27,
        act_dim=8,
        reward_dim=2,
        action_bound=(1.0,) * 8,
        fields=("qpos", "qvel", "xpos"),
        model_fields=(),
        objective_names=("forward_x", "forward_y"),
        observation=_obs_qpos2_qvel,
        reward=_reward_ant,
        terminated=_terminated_ant,
        reset_noise=_noise_uniform_normal,
    ),
    "HalfCheetah": TaskSpec(
        name="HalfCheetah",
        xml_file="half_cheetah.xml",
        edit=_edit_none,
        frame_skip=5,
        max_episode_steps=500,
        obs_dim=17,
        act_dim=6,
        reward_dim=2,
        action_bound=(1.0,) * 6,
        fields=("qpos", "qvel"),
        model_fields=(),
        objective_names=_BODY,
        observation=_obs_qpos1_qvel,
        reward=_reward_half_cheetah,
        terminated=_never_terminates,
        reset_noise=_noise_uniform_normal,
    ),
    "Hopper": TaskSpec(
        name="Hopper",
        xml_file="hopper.xml",
        edit=_edit_hopper,
        frame_skip=5,
        max_episode_steps=500,
        obs_dim=11,
        act_dim=3,
        reward_dim=2,
        action_bound=(2.0, 2.0, 4.0),
        fields=("qpos", "qvel"),
        model_fields=("qpos0",),
        objective_names=("forward", "jump"),
        observation=_obs_qpos1_clipped_qvel,
        reward=_reward_hopper,
        terminated=_terminated_hopper,
        reset_noise=_noise_hopper,
    ),
    "Hopper3": TaskSpec(
        name="Hopper3",
        xml_file="hopper.xml",
        edit=_edit_hopper,
        frame_skip=5,
        max_episode_steps=500,
        obs_dim=11,
        act_dim=3,
        reward_dim=3,
        action_bound=(2.0, 2.0, 4.0),
        fields=("qpos", "qvel"),
        model_fields=("qpos0",),
        objective_names=("forward", "jump", "energy"),
        observation=_obs_qpos1_clipped_qvel,
        reward=_reward_hopper3,
        terminated=_terminated_hopper,
        reset_noise=_noise_hopper,
    ),
    "Swimmer": TaskSpec(
        name="Swimmer",
        xml_file="swimmer.xml",
        edit=_edit_swimmer,
        frame_skip=4,
        max_episode_steps=500,
        obs_dim=8,
        act_dim=2,
        reward_dim=2,
        action_bound=(1.0, 1.0),
        fields=("qpos", "qvel"),
        model_fields=(),
        objective_names=_BODY,
        observation=_obs_qpos2_qvel,
        reward=_reward_swimmer,
        terminated=_never_terminates,
        reset_noise=_noise_uniform,
    ),
    "Walker2d": TaskSpec(
        name="Walker2d",
        xml_file="walker2d_v5.xml",
        edit=_edit_walker2d,
        frame_skip=4,
        max_episode_steps=500,
        obs_dim=17,
        act_dim=6,
        reward_dim=2,
        action_bound=(1.0,) * 6,
        fields=("qpos", "qvel"),
        model_fields=(),
        objective_names=_BODY,
        observation=_obs_qpos1_clipped_qvel,
        reward=_reward_walker2d,
        terminated=_terminated_walker2d,
        reset_noise=_noise_uniform,
    ),
    "Humanoid": TaskSpec(
        name="Humanoid",
        xml_file="humanoid.xml",
        edit=_edit_none,
        frame_skip=5,
        # SPEC §3 Humanoid note: the paper's appendix says 500 steps, but its reported HV (≈4e7)
        # needs 1000-step episodes, the original setting; we use 1000.
        max_episode_steps=1000,
        obs_dim=376,
        act_dim=17,
        reward_dim=2,
        action_bound=None,
        fields=("qpos", "qvel", "cinert", "cvel", "qfrc_actuator", "cfrc_ext", "xipos"),
        model_fields=("body_mass",),
        objective_names=_BODY,
        observation=_obs_humanoid,
        reward=_reward_humanoid,
        terminated=_terminated_humanoid,
        reset_noise=_noise_humanoid,
    ),
}
"""The seven paper tasks by name."""


def get_task(name: str) -> TaskSpec:
    """Return the :class:`TaskSpec` called ``name``.

    Args:
        name: One of ``TASKS``' keys.

    Returns:
        The task specification.

    Raises:
        ValueError: If no task has that name.

    """
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}") from None


def gather_fields(model: mujoco.MjModel, datas: Sequence[mujoco.MjData], task: TaskSpec) -> Fields:
    """Gather the arrays a task reads from ``N`` ``MjData`` objects into a fields dict.

    Args:
        model: The compiled model (source of the constant ``model_fields``).
        datas: ``N`` data objects of that model.
        task: The task whose ``fields`` / ``model_fields`` are gathered.

    Returns:
        Dict of fresh arrays: each data field stacked to shape ``(N, *field_shape)`` (float64),
        plus the unbatched model constants.

    """
    out: Fields = {
        name: np.stack([np.array(getattr(d, name), dtype=np.float64) for d in datas])
        for name in task.fields
    }
    out.update(task.model_constants(model))
    return out
