"""fpr.gym: the Gymnasium environments (checker, spaces, seeding, reward, failure flags,
the vectorised environment against the single one)."""

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import fpr  # noqa: E402
import fpr.gym as fg  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

IDS = list(fg.ENVIRONMENTS)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("action", ["rotor_speeds", "acceleration", "forces", "thrust_attitude"])
def test_check_env_passes_strictly(env_id, action):
    env = gymnasium.make(env_id, action=action)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # Only the unbounded observation box is reported; a seeded reset and step are
    # reproduced exactly (not "although similar").
    msgs = [str(w.message) for w in caught]
    assert not [m for m in msgs if "not equal" in m or "not equivalent" in m], msgs
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_match_the_documentation(env_id):
    env = gymnasium.make(env_id).unwrapped
    r = env.robot
    nr = len(env.reference_names)
    n_obs = 2 * r.n_q + 6 * r.n_spherical + 2 * nr + 1
    assert env.observation_space.shape == (n_obs,) == (len(env.observation_names),)
    assert env.action_space.shape == (4 * r.n_drones,)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    q = env.plant.q
    np.testing.assert_array_equal(obs[: r.n_q], q)
    np.testing.assert_array_equal(obs[-1 - 2 * nr : -1 - nr], info["error"])
    assert obs[-1] == pytest.approx(env.duration)
    # Action -1 / +1 are each rotor's speed limits.
    ones = np.ones(env.action_space.shape, np.float32)
    np.testing.assert_allclose(env._omega(ones), [[d.speed_max] * 4 for d in r.drones])
    np.testing.assert_allclose(env._omega(-ones), [[d.speed_min] * 4 for d in r.drones])
    acc = gymnasium.make(env_id, action="acceleration").unwrapped
    assert acc.action_space.shape == (nr,)
    inner = gymnasium.make(env_id, action="forces").unwrapped
    assert inner.action_space.shape == (3 * r.n_drones if r.n_spherical else 4,)
    assert inner.hover_forces.shape == inner.action_space.shape
    ta = gymnasium.make(env_id, action="thrust_attitude").unwrapped
    assert ta.action_space.shape == inner.action_space.shape
    with pytest.raises(ValueError, match="expected one of"):
        gymnasium.make(env_id, action="moments")


def test_seeding_reproduces_episodes():
    env = gymnasium.make("fpr/TwoDrones-v0").unwrapped
    a = env.action_space
    a.seed(5)
    actions = [a.sample() for _ in range(20)]

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for u in actions:
            out.append(env.step(u)[0])
        return np.array(out)

    e1, e2, e3 = episode(1), episode(1), episode(2)
    np.testing.assert_array_equal(e1, e2)
    assert not np.array_equal(e1[0], e3[0])  # the perturbation is drawn from np_random
    # The perturbation is on qd only, within ±init_noise, around the scenario's start.
    start = fpr.Plant.from_scenario("two_drones_thesis")
    nq = env.robot.n_q
    np.testing.assert_allclose(e1[0][:nq], start.q, atol=1e-12)
    dq = e1[0][nq : 2 * nq] - start.qd
    assert 0 < np.abs(dq).max() <= env.init_noise


def test_default_and_custom_reward():
    env = fg.FprEnv("three_drones_thesis", init_noise=0.0)
    env.reset(seed=0)
    obs, r, *_ , info = env.step(env.action_space.sample())
    nr = len(env.reference_names)
    e, ed = obs[-1 - 2 * nr : -1 - nr], obs[-1 - nr : -1]
    # The error is the passive coordinates' against the scenario's reference at t.
    ref = env.plant.reference(env.plant.t)["q"]
    np.testing.assert_allclose(e, env.plant.q[env.robot.passive_indices] - ref, atol=1e-12)
    assert r == pytest.approx(-(e @ e + 0.1 * ed @ ed))
    env2 = fg.FprEnv("three_drones_thesis", init_noise=0.0, reward=lambda info: float(info["t"]))
    env2.reset(seed=0)
    assert env2.step(env2.action_space.sample())[1] == pytest.approx(0.01)


def test_rotors_at_minimum_hit_the_ground_after_the_free_fall_time():
    """No floor: the ground is z = 0. With every rotor at its minimum speed the robot falls
    (thrust ≪ weight) and the episode terminates with hit_floor about when the lowest
    rotor, falling freely, would reach z = 0."""
    env = fg.FprEnv("three_drones_thesis", init_noise=0.0)
    env.reset(seed=0)
    h = env.plant.lowest_rotor
    g = -env.robot.gravity[2]
    t_fall = np.sqrt(2 * h / g)
    low = np.full(env.action_space.shape, -1.0, np.float32)
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(low)
        if terminated or truncated:
            break
    assert terminated and info["failure"] == "hit_floor"
    assert t_fall - 0.01 <= info["t"] <= 1.3 * t_fall


def test_lost_track_and_truncation():
    env = fg.FprEnv("two_drones_thesis", init_noise=0.0, max_error=0.05)
    env.reset(seed=0)
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(np.ones(env.action_space.shape, np.float32))
        if terminated or truncated:
            break
    assert terminated and info["failure"] == "lost_track"
    assert np.linalg.norm(info["error"]) > 0.05


def test_acceleration_level_tracks_the_scenario_with_a_pd_policy():
    """Through the controller, a PD law on the observed error (plus the reference's
    acceleration, from finite differences) flies the whole three-drone scenario: the
    episode ends truncated at the scenario's duration, never terminated."""
    env = fg.FprEnv("three_drones_thesis", action="acceleration", init_noise=0.0, frame_skip=10)
    obs, info = env.reset(seed=0)
    nr = len(env.reference_names)
    total, steps = 0.0, 0
    while True:
        e, ed = obs[-1 - 2 * nr : -1 - nr], obs[-1 - nr : -1]
        t = env.plant.t
        qdd = env.plant.reference(t)["qdd"]
        a = (qdd - 25.0 * e - 10.0 * ed) / env.accel_scale
        obs, r, terminated, truncated, info = env.step(a.astype(np.float32))
        total += r
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert env.plant.t == pytest.approx(env.duration)
    assert np.abs(info["error"]).max() < 0.05


def test_vector_env_matches_single_envs():
    n = 4
    ve = gymnasium.make_vec("fpr/ThreeDrones-v0", n, vectorization_mode="vector_entry_point", init_noise=0.0)
    assert isinstance(ve.unwrapped, fg.FprVectorEnv)
    obs, _ = ve.reset(seed=0)
    assert obs.shape == (n, 55)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.2, 0.6, (30, n, 12)).astype(np.float32)
    singles = [fg.FprEnv("three_drones_thesis", init_noise=0.0) for _ in range(n)]
    s_obs = [s.reset(seed=0)[0] for s in singles]
    np.testing.assert_array_equal(obs, np.array(s_obs))
    done = np.zeros(n, bool)
    for k in range(30):
        obs, rew, term, trunc, info = ve.step(acts[k])
        for i, s in enumerate(singles):
            if done[i]:
                continue
            o, r, te, tr, inf = s.step(acts[k, i])
            np.testing.assert_allclose(obs[i], o, atol=1e-12)
            assert rew[i] == pytest.approx(r)
            assert term[i] == te and trunc[i] == tr
            if te or tr:
                done[i] = True
    ve.close()


def test_vector_env_autoresets_next_step():
    ve = fg.FprVectorEnv("three_drones_thesis", 2, init_noise=0.0)
    ve.reset(seed=0)
    low = np.full((2, 12), -1.0, np.float32)
    low[1] = 0.3  # env 1 keeps flying a while longer
    for _ in range(200):
        obs, rew, term, trunc, info = ve.step(low)
        if term[0]:
            break
    assert term[0] and info["failure"][0] == "hit_floor"
    # Next step: env 0 is reset to the start (time left = duration), reward 0, not done.
    obs, rew, term, trunc, info = ve.step(low)
    assert obs[0, -1] == pytest.approx(ve.duration)
    assert rew[0] == 0.0 and not term[0] and not trunc[0]


def test_vector_env_custom_reward_per_env():
    ve = fg.FprVectorEnv("two_drones_thesis", 3, init_noise=0.0, frame_skip=5, reward=lambda info: info["t"])
    ve.reset(seed=0)
    _, rew, *_ = ve.step(np.zeros((3, 8), np.float32))
    np.testing.assert_allclose(rew, 0.005)


def test_vector_env_under_gymnasium_vector_wrappers():
    """Gymnasium's own vector machinery drives it: episode statistics over autoresets."""
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    ve = RecordEpisodeStatistics(fg.FprVectorEnv("three_drones_thesis", 3, init_noise=0.0))
    assert ve.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    ve.reset(seed=0)
    low = np.full((3, 12), -1.0, np.float32)
    episodes = []
    for _ in range(120):
        _, _, term, trunc, info = ve.step(low)
        if "episode" in info:
            episodes.append(info["episode"]["l"][info["_episode"]])
    # All three fall (hit_floor) after the same number of steps, then fall again.
    assert len(episodes) >= 2 and all(np.all(e == episodes[0][0]) for e in episodes)
    sync = gymnasium.make_vec("fpr/TwoDrones-v0", 2, vectorization_mode="sync")
    obs, _ = sync.reset(seed=0)
    assert obs.shape == (2, 29)
    sync.close()


def test_acceleration_action_is_the_reference_acceleration():
    """Two drones: after 1 s at zero command, a constant command a = +1 m/s² on z1 and z2
    for 0.5 s changes the joint points' vertical velocities by a·t = 0.5 m/s (the outer
    loop's computed torque asks for ÿ = a; the inner loop and rotors deliver it)."""
    env = fg.FprEnv("two_drones_thesis", action="acceleration", init_noise=0.0)
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.zeros(4, np.float32))
    _, yd0 = env._track.y(env.plant.q, env.plant.qd)
    a = np.array([0, 1.0, 0, 1.0]) / env.accel_scale
    for _ in range(50):
        *_, info = env.step(a.astype(np.float32))
    _, yd1 = env._track.y(env.plant.q, env.plant.qd)
    np.testing.assert_allclose(yd1 - yd0, [0, 0.5, 0, 0.5], atol=0.02)
    assert info["failure"] is None


def _static_residual(robot, q, eta, forces):
    """``J_pᵀ F − c_t`` at rest: zero for forces that hold the robot (E2.17 with q̈ = q̇ = 0)."""
    d = robot.dynamics(q, np.zeros_like(q), eta, np.zeros_like(eta))
    return d.j_p.T @ forces - d.c_t


@pytest.mark.parametrize("scenario", ["two_drones_thesis", "three_drones_thesis"])
def test_forces_level_hover_forces_hold_the_robot(scenario):
    """The inner-loop action level on the rapier plant: ``a = 0`` (the static equilibrium
    of the start's configuration, ``J_pᵀ F = c_t``, checked against the model's statics)
    holds the robot, from rest, for 2 s; 2 N less per vertical force makes it sink — the
    inner loop delivers the forces it is given. The spherical drones start at the
    attitude those forces need (the thesis's tilted start would make a transient that
    constant forces, with no outer loop, cannot recover); the two-drone robot starts as
    its scenario does."""
    env = fg.FprEnv(scenario, action="forces", init_noise=0.0)
    env.reset(seed=0)
    r = env.robot
    st = env.plant.state
    q = st["q"]
    res = _static_residual(r, q, st["eta"], env.hover_forces)
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(env.hover_forces)), res
    if r.n_spherical:
        probe = fpr.Controller(r, dt=env.plant.dt)
        _, s = probe.step_inner({"q": q, "qd": 0 * q, "eta": st["eta"], "eta_dot": 0 * st["eta"]}, env.hover_forces)
        eta = np.asarray(s["qa_desired_raw"])
        env.plant.reset(q, 0 * q, eta, 0 * eta)
    else:
        env.plant.reset(q, 0 * q)
    env.controller.reset()
    y0, _ = env._track.y(env.plant.q, env.plant.qd)
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(200):
        *_, info = env.step(zero)
        # (The scenario's reference moves on: its tracking error is not the point here.)
        assert info["failure"] in (None, "lost_track"), info["failure"]
    y1, _ = env._track.y(env.plant.q, env.plant.qd)
    drift = np.max(np.abs(y1 - y0))
    print(f"{scenario}: hover forces for 2 s from rest, largest drift of the reference coordinates {drift:.2e} (m, rad)")
    assert drift < HOVER_DRIFT[scenario], (y1 - y0)
    # Less vertical force: the robot sinks.
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    vertical = slice(1, None, 2) if r.n_spherical == 0 else slice(2, None, 3)
    a[vertical] = -2.0 / env.force_scale
    for _ in range(100):
        env.step(a.astype(np.float32))
    assert env.plant.q[2] < q[2] - 0.05, (env.plant.q[2], q[2])


#: Largest drift (m or rad) of the reference coordinates over 2 s at the hover forces
#: from rest, measured on 2026-12-18: two drones 0.041 (the drones' attitude transient
#: from the scenario's start; bound 1.2x), three drones 6e-13 (started in equilibrium:
#: the rapier plant stays at the model's static equilibrium; bound at 1e-9, rounding).
HOVER_DRIFT = {"two_drones_thesis": 0.05, "three_drones_thesis": 1e-9}


def test_forces_level_a_lateral_force_accelerates_the_robot_as_newton_says():
    """Two drones at hover forces, then +1 N along y on both joint points for 2 s: the
    robot's centre of mass gains ``2 N / m_total × t`` in y (the lumped mass of the
    decoupled model is the whole robot), less what the attitude filters' lag takes
    (the drones must tilt first): measured 94.7 % (2026-12-18), bounded to 85–100 %."""
    env = fg.FprEnv("two_drones_thesis", action="forces", init_noise=0.0)
    env.reset(seed=0)
    zero = np.zeros(4, np.float32)
    for _ in range(50):
        env.step(zero)
    mass = env.plant.total_mass
    p0 = np.asarray(env.plant.linear_momentum)
    a = np.array([1.0, 0.0, 1.0, 0.0]) / env.force_scale
    for _ in range(200):
        env.step(a.astype(np.float32))
    dv = (np.asarray(env.plant.linear_momentum)[1] - p0[1]) / mass
    expected = 2.0 / mass * 2.0
    print(f"lateral 2 N for 2 s: centre-of-mass y velocity gained {dv:.4f} m/s, impulse/mass {expected:.4f} m/s")
    assert 0.85 * expected < dv < 1.0 * expected


@pytest.mark.parametrize("scenario", ["three_drones_thesis", "two_drones_thesis"])
def test_thrust_attitude_level_is_the_inner_loops_setpoint(scenario):
    """``action="thrust_attitude"``: the thrusts and angles commanded are the setpoints the
    inner loop flies — its status shows each drone's thrust ``f_i`` as its desired thrust
    and, for spherical drones, ``(φ_i, θ_i)`` as its unfiltered attitude setpoint (E2.32
    applied to the forces of :func:`forces_from_thrust_attitude`: the map and its inverse
    agree with the controller's own, not only with each other)."""
    env = fg.FprEnv(scenario, action="thrust_attitude", init_noise=0.0)
    env.reset(seed=0)
    r = env.robot
    rng = np.random.default_rng(3)
    a = rng.uniform(-0.3, 0.3, env.action_space.shape)
    values = env.hover_thrust_attitude + a * env._ta_scale
    forces = fg.forces_from_thrust_attitude(r, values)
    np.testing.assert_allclose(fg.thrust_attitude_from_forces(r, forces), values, atol=1e-12)
    c = fpr.Controller(r, dt=env.plant.dt)
    p = env.plant
    est = {"q": p.q, "qd": p.qd} if r.n_spherical == 0 else {"q": p.q, "qd": p.qd, "eta": p.eta, "eta_dot": p.eta_dot}
    omega, st = c.step_inner(est, forces)
    per = 3 if r.n_spherical else 2
    # (Two drones: the lateral laws' small force along x adds to the thrust, ~1e-8 here.)
    np.testing.assert_allclose(st["thrust_desired"], values[0::per], rtol=1e-12 if r.n_spherical else 1e-6)
    if r.n_spherical:
        raw = np.asarray(st["qa_desired_raw"]).reshape(-1, 3)
        np.testing.assert_allclose(raw[:, 0], values[1::3], atol=1e-12)
        np.testing.assert_allclose(raw[:, 1], values[2::3], atol=1e-12)
    else:
        # The rows of q_a other than ψ, in the robot file's order; φ_i^d = α_i for a drone
        # whose rotor axis is its z, π + α_i for the reversed one: equal modulo π.
        rows = [n for n in r.attitude_coordinates if n != "psi"]
        raw = np.asarray(st["qa_desired_raw"])
        for i, name in enumerate(["phi1", "phi2"]):
            assert abs(np.sin(raw[rows.index(name)] - values[2 * i + 1])) < 1e-9, (name, raw, values)
    # The env applies the same command (one plant tick, frame skip 1).
    env1 = fg.FprEnv(scenario, action="thrust_attitude", init_noise=0.0, frame_skip=1)
    env1.reset(seed=0)
    *_, info = env1.step(a.astype(np.float32))
    np.testing.assert_allclose(info["omega"], omega, rtol=1e-6)
