"""Gymnasium environments on fpr's plant (``pip install "fpr[gym]"``).

Importing this module registers three environments with Gymnasium::

    import gymnasium, fpr.gym
    env = gymnasium.make("fpr/ThreeDrones-v0")            # or "fpr.gym:fpr/ThreeDrones-v0"
    envs = gymnasium.make_vec("fpr/ThreeDrones-v0", 8, vectorization_mode="vector_entry_point")

=======================  ===========================  ================================
id                       scenario                     robot
=======================  ===========================  ================================
``fpr/ThreeDrones-v0``   ``three_drones_thesis``      three drones on spherical joints
``fpr/TwoDrones-v0``     ``two_drones_thesis``        two rigid drones (simulation)
``fpr/Experiment-v0``    ``experiment_26s_low``       the prototype, floor and stands
=======================  ===========================  ================================

Each episode is the scenario's flight: the plant (:meth:`fpr.Plant.from_scenario`: the
scenario's plant robot, floor, actuator models — motor lag and delay, thrust drift, drag
— and start), its reference trajectory for the reward, its duration for truncation. The
agent sees the **true** state (the scenario's sensing, noise and estimator, is not
simulated here). One env step is ``frame_skip`` plant ticks of ``dt`` (default 10 x 1 ms:
100 Hz) with the action held.

Observation (``Box`` of float64, unbounded), in this order: ``q`` ``(n_q,)``, ``qd``
``(n_q,)``, ``eta``, ``eta_dot`` ``(3 n_s,)`` (Bryant angles of spherical drones, rad),
the tracking error ``e = y - y_ref`` and its rate ``ė`` ``(n_r,)`` on the controller's
reference coordinates ``y`` (``q_p`` for the cascade; ``q_x = [y1, z1, y2, z2]``, the
joint points in the robot plane, m, for two drones), and the time left ``T - t`` (s).
:attr:`FprEnv.observation_names` names every entry.

Action (``Box`` of float32 in ``[-1, 1]``), ``action=``:

* ``"rotor_speeds"`` (default), ``(4 n,)``: rotor speed commands drone by drone, mapped
  linearly onto ``[speed_min, speed_max]`` of each drone's rotors (rad/s), then through
  the scenario's actuator models.
* ``"acceleration"``, ``(n_r,)``: an acceleration command ``a · accel_scale`` (m/s² or
  rad/s², default 5) on the reference coordinates ``y``, executed by the thesis's
  controller (:class:`fpr.Controller`, the robot file's gains): its outer loop is given the
  setpoint ``(y, ẏ, a)`` at the current state, so its computed-torque law (E2.36) asks for
  ``ÿ = a``, and its inner loop (attitude, rotor allocation) produces the rotor speeds. The
  controller runs at every plant tick (1 kHz) with the command held over the env step.
  The controller's workspace limits (``q_min``, ``q_max`` of the robot file) still clamp
  that setpoint: outside them the command is no longer a pure acceleration. Velocities
  are not corrected (``a = 0`` holds them): from the three-drone scenario's tilted start
  the robot drifts away unless the agent acts.
* ``"forces"``, ``(n_f,)``: the thesis's inner loop alone (:meth:`fpr.Controller.step_inner`)
  — the agent is the outer loop. The action is the joint forces ``ν_J`` the outer loop
  would compute (E2.29, E3.61), ``F_hover + a · force_scale`` (N, default 5 N):
  ``F_hover`` the static equilibrium at the scenario's start (``J_pᵀ F = c_t`` at rest,
  least squares), then ``(3 n,)`` world ``[x, y, z]`` per joint point for the cascade,
  ``(4,)`` ``[y1, z1, y2, z2]`` in the robot plane for two drones. The controller turns
  each drone's force into its thrust and attitude setpoint (E2.31–E2.32, E3.69–E3.70),
  filters it and flies it by the sliding-mode attitude loop and the rotor allocation, at
  every plant tick; headings ``ψ^d = 0`` (and ``x_G^d = 0`` for two drones). ``a = 0``
  holds the start's weight: the robot stays nearly still from rest, and drifts where
  the state moves it.
* ``"thrust_attitude"``: the same inner loop given each drone's thrust and attitude
  setpoint instead of its force — spherical drones ``(3 n,)`` ``[f_i, φ_i^d, θ_i^d]`` per
  drone (``R_x(φ) R_y(θ)`` at ``ψ^d = 0``, the cascade's convention, E2.32); two-drone
  robots ``(4,)`` ``[f_1, α_1, f_2, α_2]``: thrust and its tilt from the vertical in the
  robot plane, positive towards ``−y`` (the drone's ``φ^d`` for a drone whose rotor axis
  is its frame's ``z``, ``φ^d = π + α`` for a reversed one, E3.69–E3.70; the lateral laws
  keep ``θ_i`` and ``x_G``). Each is ``hover + a · scale`` (``force_scale``
  N for thrusts, ``angle_scale`` rad, default 0.5, for angles), the hover values those of
  ``F_hover``; :func:`forces_from_thrust_attitude` is the map to the joint forces
  (the inverse of E2.32 / E3.69–E3.70, which the inner loop then applies).

Reward: ``reward(info) -> float``, replaceable; default :func:`tracking_reward`,
``-(|e|² + 0.1 |ė|²)`` (a perfect tracker gets 0). ``info`` (also returned by ``step``):
``t``, ``error``, ``error_rate``, ``reference``, ``omega`` (rotor commands ``(n, 4)``),
``floor_clearance``, ``failure`` (None or ``"diverged"`` / ``"hit_floor"`` /
``"lost_track"``).

Termination on the failure flags: ``diverged`` (non-finite state or more than 100 m from
the origin, fpr-sim's test), ``hit_floor`` (a rotor centre below the floor — ``z = 0``
without one; a drone standing on its gear is not a failure, one tipped over is),
``lost_track`` (``|e| > max_error``, default 1). Truncation at the scenario's duration.

Seeding per Gymnasium: ``reset(seed=s)`` seeds :attr:`np_random`, which draws the
initial perturbation (``qd`` uniform in ``±init_noise`` on every coordinate, default
0.05 m/s or rad/s); the same seed gives the same episode (the plant is deterministic).

:class:`FprVectorEnv` steps ``N`` plants in one Rust call (:class:`fpr.PlantBatch`, the
GIL released), Gymnasium's vector API with next-step autoreset; rotor-speed actions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from . import Controller, Plant, PlantBatch

__all__ = [
    "FprEnv",
    "FprVectorEnv",
    "tracking_reward",
    "hover_forces",
    "forces_from_thrust_attitude",
    "thrust_attitude_from_forces",
    "ENVIRONMENTS",
]

#: Registered ids and their scenarios.
ENVIRONMENTS = {
    "fpr/ThreeDrones-v0": "three_drones_thesis",
    "fpr/TwoDrones-v0": "two_drones_thesis",
    "fpr/Experiment-v0": "experiment_26s_low",
}

ACTIONS = ("rotor_speeds", "acceleration", "forces", "thrust_attitude")


def tracking_reward(info: dict[str, Any]) -> float:
    """``-(|e|² + 0.1 |ė|²)`` on the reference coordinates (m, rad; m/s, rad/s)."""
    e, ed = info["error"], info["error_rate"]
    return -float(e @ e + 0.1 * (ed @ ed))


class _Tracking:
    """Reference coordinates ``y`` of a robot, their rates, errors against a reference."""

    def __init__(self, robot, names: list[str]):
        self.robot = robot
        self.two_drone = names[:4] == ["y1", "z1", "y2", "z2"]
        self.passive = np.array(robot.passive_indices)

    def y(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``y``, ``ẏ`` at one state, or ``(N, n_r)`` for a batch."""
        if not self.two_drone:
            return q[..., self.passive], qd[..., self.passive]
        if q.ndim == 1:
            k = self.robot.kinematics(q)
            p, j = k.joint_points, k.joint_jacobians
        else:
            k = self.robot.kinematics_batch(q)
            p, j = k.joint_points, k.joint_jacobians
        v = np.einsum("...iak,...k->...ia", j[..., :3, :], qd)
        y = p[..., :2, 1:3].reshape(*q.shape[:-1], 4)
        yd = v[..., :2, 1:3].reshape(*q.shape[:-1], 4)
        return y, yd


def hover_forces(robot, state: dict[str, np.ndarray]) -> np.ndarray:
    """The joint forces ``ν_J`` (N) that hold ``robot`` at rest in ``state``'s configuration
    (``q``; the spherical drones' ``eta``): the least-squares solution of ``J_pᵀ F = c_t``
    with ``q̇ = 0`` (E2.17 in static equilibrium), laid out as
    :meth:`fpr.Controller.step_inner` takes them."""
    q = np.asarray(state["q"], dtype=np.float64)
    eta = np.asarray(state.get("eta", np.zeros(3 * robot.n_spherical)), dtype=np.float64)
    d = robot.dynamics(q, np.zeros_like(q), eta, np.zeros_like(eta))
    f, *_ = np.linalg.lstsq(d.j_p.T, d.c_t, rcond=None)
    return f


def forces_from_thrust_attitude(robot, values: np.ndarray) -> np.ndarray:
    """The joint forces ``ν_J`` (N) of thrusts and attitude setpoints: spherical drones
    ``[f, φ, θ]`` per drone → ``f · R_x(φ) R_y(θ) e_z = f [sθ, −sφ cθ, cφ cθ]`` (E2.32's
    inverse); two-drone robots ``[f_1, α_1, f_2, α_2]`` → ``[y, z]`` per joint point,
    ``f (−sin α, cos α)`` (thrust tilted by ``α`` from the vertical in the robot plane)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if robot.n_spherical > 0:
        f, phi, theta = v[0::3], v[1::3], v[2::3]
        out = np.stack([f * np.sin(theta), -f * np.sin(phi) * np.cos(theta), f * np.cos(phi) * np.cos(theta)], axis=1)
        return out.reshape(-1)
    f, alpha = v[0::2], v[1::2]
    return np.stack([-f * np.sin(alpha), f * np.cos(alpha)], axis=1).reshape(-1)


def thrust_attitude_from_forces(robot, forces: np.ndarray) -> np.ndarray:
    """The inverse of :func:`forces_from_thrust_attitude` (the thrust and angles the inner
    loop computes from ``ν_J``, E2.32 / E3.69–E3.70 at ``f_x = 0``)."""
    F = np.asarray(forces, dtype=np.float64).reshape(robot.n_drones, -1)
    f = np.linalg.norm(F, axis=1)
    if robot.n_spherical > 0:
        phi = -np.arctan2(F[:, 1], F[:, 2])
        theta = np.arcsin(F[:, 0] / f)
        return np.stack([f, phi, theta], axis=1).reshape(-1)
    alpha = np.arctan2(-F[:, 0], F[:, 1])
    return np.stack([f, alpha], axis=1).reshape(-1)


def _rotor_limits(robot) -> tuple[np.ndarray, np.ndarray]:
    lo = np.repeat([d.speed_min for d in robot.drones], 4)
    hi = np.repeat([d.speed_max for d in robot.drones], 4)
    return lo, hi


def _observation_names(robot, ref_names: list[str]) -> list[str]:
    eta = [f"{a}_{d}" for d in robot.drone_names for a in ("phi", "theta", "psi")][: 3 * robot.n_spherical]
    return [
        *robot.coordinates,
        *(f"d_{c}" for c in robot.coordinates),
        *eta,
        *(f"d_{c}" for c in eta),
        *(f"e_{c}" for c in ref_names),
        *(f"de_{c}" for c in ref_names),
        "time_left",
    ]


class FprEnv(gymnasium.Env):
    """One fpr scenario as a Gymnasium environment (see the module documentation).

    ``FprEnv(scenario="three_drones_thesis", *, action="rotor_speeds", frame_skip=10,
    reward=None, max_error=1.0, init_noise=0.05, accel_scale=5.0, robot=None)``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str = "three_drones_thesis",
        *,
        action: str = "rotor_speeds",
        frame_skip: int = 10,
        reward: Callable[[dict[str, Any]], float] | None = None,
        max_error: float = 1.0,
        init_noise: float = 0.05,
        accel_scale: float = 5.0,
        force_scale: float = 5.0,
        angle_scale: float = 0.5,
        robot=None,
        render_mode: str | None = None,
    ):
        if action not in ACTIONS:
            raise ValueError(f"action={action!r}: expected one of {ACTIONS}")
        if frame_skip < 1:
            raise ValueError(f"frame_skip={frame_skip}: expected at least 1 plant tick per step")
        self.plant = Plant.from_scenario(scenario, robot)
        self.robot = self.plant.robot
        self.scenario = scenario
        self.action_level = action
        self.frame_skip = int(frame_skip)
        self.reward_fn = reward or tracking_reward
        self.max_error = float(max_error)
        self.init_noise = float(init_noise)
        self.accel_scale = float(accel_scale)
        self.force_scale = float(force_scale)
        self.angle_scale = float(angle_scale)
        self.render_mode = render_mode
        self.dt = self.plant.dt * self.frame_skip
        self.duration = float(self.plant.duration)
        ref = self.plant.reference(0.0)
        self.reference_names = list(ref["names"])
        self._track = _Tracking(self.robot, self.reference_names)
        self.observation_names = _observation_names(self.robot, self.reference_names)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(self.observation_names),), np.float64)
        n = self.robot.n_drones
        if action == "rotor_speeds":
            self.action_space = spaces.Box(-1.0, 1.0, (4 * n,), np.float32)
        elif action == "acceleration":
            self.action_space = spaces.Box(-1.0, 1.0, (len(self.reference_names),), np.float32)
            self.controller = Controller(self.robot, dt=self.plant.dt)
        else:
            self.controller = Controller(self.robot, dt=self.plant.dt)
            self.hover_forces = hover_forces(self.robot, self.plant.state)
            self.action_space = spaces.Box(-1.0, 1.0, (self.controller.inner_forces,), np.float32)
            if action == "thrust_attitude":
                self.hover_thrust_attitude = thrust_attitude_from_forces(self.robot, self.hover_forces)
                spherical = self.robot.n_spherical > 0
                per = np.array([self.force_scale, self.angle_scale, self.angle_scale] if spherical else [self.force_scale, self.angle_scale])
                self._ta_scale = np.tile(per, self.robot.n_drones)
        self._lo, self._hi = _rotor_limits(self.robot)
        self._floor = (self.plant.floor or {}).get("height", 0.0)

    # -- helpers shared with the vector env --------------------------------------------
    def _omega(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        w = self._lo + 0.5 * (a + 1.0) * (self._hi - self._lo)
        return w.reshape(self.robot.n_drones, 4)

    def _controller_omega(self, action: np.ndarray) -> np.ndarray:
        p = self.plant
        q, qd = p.q, p.qd
        y, yd = self._track.y(q, qd)
        acc = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0) * self.accel_scale
        if self._track.two_drone:
            est = {"q": q, "qd": qd}
        else:
            est = {"q": q, "qd": qd, "eta": p.eta, "eta_dot": p.eta_dot}
        omega, _ = self.controller.step(est, {"q": y, "qd": yd, "qdd": acc})
        return omega

    def _inner_omega(self, action: np.ndarray) -> np.ndarray:
        p = self.plant
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if self.action_level == "thrust_attitude":
            forces = forces_from_thrust_attitude(self.robot, self.hover_thrust_attitude + a * self._ta_scale)
        else:
            forces = self.hover_forces + a * self.force_scale
        if self._track.two_drone:
            est = {"q": p.q, "qd": p.qd}
        else:
            est = {"q": p.q, "qd": p.qd, "eta": p.eta, "eta_dot": p.eta_dot}
        omega, _ = self.controller.step_inner(est, forces)
        return omega

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        p = self.plant
        q, qd = p.q, p.qd
        ref = p.reference()
        y, yd = self._track.y(q, qd)
        e = y - ref["q"]
        ed = yd - ref["qd"]
        obs = np.concatenate([q, qd, p.eta, p.eta_dot, e, ed, [self.duration - p.t]])
        info = {
            "t": p.t,
            "error": e,
            "error_rate": ed,
            "reference": ref["q"],
            "floor_clearance": p.floor_clearance,
            "failure": self._failure(e),
        }
        return obs, info

    def _failure(self, e: np.ndarray) -> str | None:
        p = self.plant
        if not p.healthy or not np.all(np.isfinite(e)):
            return "diverged"
        if p.lowest_rotor < self._floor:
            return "hit_floor"
        if np.linalg.norm(e) > self.max_error:
            return "lost_track"
        return None

    # -- Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.plant.reset()
        st = self.plant.state
        if self.init_noise > 0:
            qd = st["qd"] + self.np_random.uniform(-self.init_noise, self.init_noise, st["qd"].shape)
            self.plant.reset(st["q"], qd, st["eta"], st["eta_dot"], omega=self.plant.rotor_speeds)
        if self.action_level != "rotor_speeds":
            self.controller.reset()
        obs, info = self._observe()
        return obs, info

    def step(self, action):
        if self.action_level == "rotor_speeds":
            omega = self._omega(action)
            self.plant.step(omega, steps=self.frame_skip)
        else:
            # The controller runs at every plant tick (its inner loop needs the 1 kHz of
            # the thesis), the acceleration command held over the env step.
            law = self._controller_omega if self.action_level == "acceleration" else self._inner_omega
            for _ in range(self.frame_skip):
                omega = law(action)
                self.plant.step(omega)
        obs, info = self._observe()
        info["omega"] = omega
        reward = float(self.reward_fn(info))
        terminated = info["failure"] is not None
        truncated = not terminated and self.plant.t >= self.duration - 1e-9
        if not np.all(np.isfinite(obs)):
            obs = np.nan_to_num(obs, nan=0.0, posinf=1e6, neginf=-1e6)
        return obs, reward, terminated, truncated, info


class FprVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`FprEnv` (rotor-speed actions) stepped in one Rust
    call (:class:`fpr.PlantBatch`, GIL released), next-step autoreset.

    ``FprVectorEnv(scenario, num_envs, *, frame_skip=10, reward=None, max_error=1.0,
    init_noise=0.05, threads=1)``; ``reward`` is called once per env with its ``info``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        scenario: str = "three_drones_thesis",
        num_envs: int = 1,
        *,
        frame_skip: int = 10,
        reward: Callable[[dict[str, Any]], float] | None = None,
        max_error: float = 1.0,
        init_noise: float = 0.05,
        threads: int = 1,
        robot=None,
        action: str = "rotor_speeds",
        render_mode: str | None = None,
    ):
        if action != "rotor_speeds":
            raise ValueError(f"action={action!r}: the vectorised environment takes rotor speeds only")
        self.batch = PlantBatch.from_scenario(scenario, num_envs, robot, threads)
        self._single = FprEnv(scenario, frame_skip=frame_skip, robot=robot, init_noise=init_noise)
        self.num_envs = num_envs
        self.robot = self.batch.robot
        self.frame_skip = int(frame_skip)
        self.reward_fn = reward or tracking_reward
        self.max_error = float(max_error)
        self.init_noise = float(init_noise)
        self.single_observation_space = self._single.observation_space
        self.single_action_space = self._single.action_space
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.duration = self._single.duration
        self._track = self._single._track
        self._lo, self._hi = self._single._lo, self._single._hi
        self._floor = self._single._floor
        self._autoreset = np.zeros(num_envs, dtype=bool)
        # Rotors at the scenario's first command (a fresh scenario plant's speeds).
        self._omega0 = self._single.plant.rotor_speeds

    def _reset_one(self, i: int) -> None:
        b = self.batch
        b.reset(i)
        if self.init_noise > 0:
            qd = b.qd[i] + self.np_random.uniform(-self.init_noise, self.init_noise, b.qd.shape[1])
            b.reset(i, b.q[i], qd, b.eta[i], b.eta_dot[i], omega=self._omega0)

    def _observe(self):
        b = self.batch
        q, qd, t = b.q, b.qd, b.t
        y, yd = self._track.y(q, qd)
        refs = b.references()
        r, rd = refs["q"], refs["qd"]
        e, ed = y - r, yd - rd
        obs = np.concatenate([q, qd, b.eta, b.eta_dot, e, ed, (self.duration - t)[:, None]], axis=1)
        return obs, e, ed, r

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, list):
            seed = seed[0]
        super().reset(seed=seed)
        for i in range(self.num_envs):
            self._reset_one(i)
        self._autoreset[:] = False
        obs, _, _, _ = self._observe()
        return obs, {}

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1), -1.0, 1.0)
        omega = (self._lo + 0.5 * (a + 1.0) * (self._hi - self._lo)).reshape(self.num_envs, -1, 4)
        resetting = self._autoreset.copy()
        self.batch.step(omega, steps=self.frame_skip)
        # Next-step autoreset: the envs done at the last step are reset now (after the
        # batch step, which moved them too: one Rust call for all) and report their start.
        for i in np.flatnonzero(resetting):
            self._reset_one(int(i))
        obs, e, ed, r = self._observe()
        t = self.batch.t
        finite = np.all(np.isfinite(e), axis=1)
        diverged = ~np.array(self.batch.healthy) | ~finite
        hit = ~diverged & (self.batch.lowest_rotor < self._floor)
        lost = ~diverged & ~hit & (np.linalg.norm(np.where(finite[:, None], e, 0.0), axis=1) > self.max_error)
        failures = np.full(self.num_envs, None, dtype=object)
        failures[diverged], failures[hit], failures[lost] = "diverged", "hit_floor", "lost_track"
        terminated = diverged | hit | lost
        truncated = ~terminated & (t >= self.duration - 1e-9)
        if self.reward_fn is tracking_reward:
            reward = -(np.einsum("ij,ij->i", e, e) + 0.1 * np.einsum("ij,ij->i", ed, ed))
        else:
            reward = np.array([
                self.reward_fn({"t": float(t[i]), "error": e[i], "error_rate": ed[i], "reference": r[i],
                                "omega": omega[i], "failure": failures[i]})
                for i in range(self.num_envs)
            ])
        # Next-step autoreset: the envs reset at this step report their start, reward 0.
        failures[resetting] = None
        reward[resetting] = 0.0
        terminated &= ~resetting
        truncated &= ~resetting
        self._autoreset = terminated | truncated
        obs = np.nan_to_num(obs, nan=0.0, posinf=1e6, neginf=-1e6)
        return obs, reward, terminated, truncated, {"failure": failures}


def _register() -> None:
    for env_id, scenario in ENVIRONMENTS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="fpr.gym:FprEnv",
            vector_entry_point="fpr.gym:FprVectorEnv",
            kwargs={"scenario": scenario},
        )


_register()
