"""fpr.WrenchObserver and the push scenario's /external_wrench channel (issue 17 §1).

Closed form: the robot held at rest (q̇ = 0) with no thrust is held by an external
support whose generalized force on the platform's z is the whole weight, M |g| (a
vertical force anywhere on the robot moves with z one to one); the observer's residual
follows a constant external force as a first-order lag, τ̂(t) = τ_e (1 − e^{−K_o t}).
"""

import numpy as np
import pytest

import fpr
from conftest import robot_path


@pytest.fixture(scope="module")
def three():
    return fpr.Robot.load(robot_path("three_drones"))


def rest(robot):
    q = np.zeros(robot.n_q)
    for i, c in enumerate(robot.coordinates):
        q[i] = {"z": 1.0, "q1": -0.5, "q2": -0.5, "q3": -0.5}.get(c, 0.0)
    return q


def weight(robot):
    g = np.linalg.norm(robot.gravity)
    return (robot.body_masses.sum() + robot.drone_masses.sum()) * g


@pytest.mark.parametrize("gain", [5.0, 15.0])
def test_support_force_at_rest_follows_the_first_order_lag(three, gain):
    obs = fpr.WrenchObserver(three, model="decoupled", gain=gain)
    assert obs.names == three.passive_coordinates and obs.model == "decoupled" and obs.gain == gain
    q, qd = rest(three), np.zeros(three.n_q)
    forces = np.zeros((three.n_drones, 3))
    forces[0, 2] = 3.0  # drone 0 lifts 3 N: the support carries M|g| − 3 N
    dt = 1e-3
    iz, ix, iy = (obs.names.index(c) for c in ("z", "x", "y"))
    want = weight(three) - 3.0
    worst = 0.0
    first = obs.update(q, qd, forces, dt=dt)
    assert np.all(first == 0.0)
    for k in range(1, 400):
        tau = obs.update(q, qd, forces, dt=dt)
        lag = want * (1.0 - np.exp(-gain * k * dt))
        worst = max(worst, abs(tau[iz] - lag), abs(tau[ix]), abs(tau[iy]))
    assert worst < 1e-6 * want, worst
    np.testing.assert_allclose(obs.external, tau)
    w = obs.wrench_at("P", [0.0, 0.0, 0.0])
    assert w["force"].shape == (3,) and w["moment"].shape == (3,) and w["rank"] == 6
    # Rotor speeds instead of forces: zero speeds, no thrust — the support carries M|g|.
    obs.reset()
    for k in range(200):
        tau = obs.update(q, qd, omega=np.zeros((three.n_drones, 4)), eta=np.zeros(3 * three.n_spherical), dt=dt)
    lag = weight(three) * (1.0 - np.exp(-gain * 199 * dt))
    assert abs(tau[iz] - lag) < 1e-6 * lag


def test_bad_input_is_refused(three):
    with pytest.raises(fpr.ParameterError, match="gain"):
        fpr.WrenchObserver(three, gain=-1.0)
    with pytest.raises(fpr.ParameterError, match="kalman"):
        fpr.WrenchObserver(three, model="kalman")
    with pytest.raises(fpr.ParameterError, match="full"):
        fpr.WrenchObserver(three, model="full")  # spherical drones
    obs = fpr.WrenchObserver(three)
    q, qd = rest(three), np.zeros(three.n_q)
    with pytest.raises(fpr.DimensionError, match="forces"):
        obs.update(q, qd, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="not both nor neither"):
        obs.update(q, qd)
    obs.update(q, qd, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="tool"):
        obs.wrench_at("tool")
    bad = q.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError):
        obs.update(bad, qd, np.zeros((3, 3)))


def test_push_scenario_estimate_beside_the_truth(three, tmp_path):
    path = tmp_path / "push.mcap"
    run = fpr.simulate(scenario="push_three_drones", out=path, every=10)
    assert run.external_wrench_names == three.passive_coordinates
    assert run.external_wrench.shape == (len(run.t), three.n_p) and run.point_wrench.shape == (len(run.t), 6)
    f_hat, f_true, t = run.point_wrench[:, :3], run.push_force, run.t
    assert f_true[(t > 6.1) & (t < 7.4), 0].min() == 5.0 and np.abs(f_true[t < 6.0]).max() == 0.0
    err = np.linalg.norm(f_hat - f_true, axis=1)
    assert err[(t > 5.0) & (t < 6.0)].max() < 0.2
    assert err[(t > 6.3) & (t < 7.5)].max() < 0.25
    log = fpr.read_mcap(path)
    ch = log["/external_wrench"]
    e = np.hypot(ch["force_x"] - ch["true_force_x"], ch["force_y"] - ch["true_force_y"])
    tl = ch["t"]
    assert ch["true_force_x"].max() == 5.0
    assert e[(tl > 6.3) & (tl < 7.5)].max() < 0.25 and e[(tl > 5.0) & (tl < 6.0)].max() < 0.2
