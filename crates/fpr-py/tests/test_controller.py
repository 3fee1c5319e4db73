"""fpr.Controller: the chapter-2 cascade and the two-drone controller from Python.

Independent references: the decoupled model exposed by fpr (M_t, c_t, J_p, R_r) with
numpy linear algebra, the rotor constants, the PID law written out, and the simulator
(a Rust-side reference: replaying a simulated flight's measurements through a fresh
Controller must give the simulator's rotor commands exactly).
"""

import numpy as np
import pytest

import fpr
from conftest import Q3, QD3, robot_path

Q_HOVER = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5])


def hover_attitude(f):
    """Bryant angles (ψ = 0) putting the drone's z axis along f: R_x(φ)R_y(θ)e_z = f/|f|."""
    u = f / np.linalg.norm(f)
    return np.array([np.arctan2(-u[1], u[2]), np.arcsin(u[0]), 0.0])


def bryant(e):
    from fpr.plot import _bryant

    return _bryant(np.asarray(e))


def static_forces(robot, q):
    """World forces at the O_i holding the robot still: J_pᵀ f = c_t (q̇ = 0)."""
    dyn = robot.dynamics(q, np.zeros(robot.n_q))
    return np.linalg.solve(dyn.j_p.T, dyn.c_t).reshape(robot.n_drones, 3)


def cascade_inputs(robot, q, qd, eta, q_ref=None, qd_ref=None):
    p = robot.passive_indices
    est = {"q": q, "qd": qd, "eta": eta, "eta_dot": np.zeros(3 * robot.n_drones)}
    sp = {"q": q[p] if q_ref is None else q_ref, "qd": qd[p] if qd_ref is None else qd_ref}
    return est, sp


def test_kind_and_params(three, two, proto):
    c = fpr.Controller(three)
    assert (c.kind, c.law, c.dt, c.n_drones) == ("cascade", "pid", 0.001, 3)
    p = c.params
    # Values of robots/three_drones.toml's [controller] table.
    np.testing.assert_array_equal(p["outer"]["kp"], np.full(9, 4.0))
    np.testing.assert_array_equal(p["outer"]["ki"], np.full(9, 1.0))
    np.testing.assert_array_equal(p["inner"]["ks"], np.full(9, 15.0))
    assert p["filter"] == {"order": 3, "cutoff_hz": 5.0}
    assert p["q_max"][6] == -0.15
    c2 = fpr.Controller(two)
    assert (c2.kind, c2.law, c2.n_drones) == ("two_drone", "adaptive", 2)
    assert c2.params["adaptive"]["gamma"] == 0.01
    assert c2.params["lateral"]["kd_psi"] == 3.0
    np.testing.assert_array_equal(fpr.Controller(proto).params["inner"]["ks"], [9.0, 15.0, 15.0, 15.0])
    assert "Controller(robot='three_drones'" in repr(c)


def test_overrides(three, two):
    c = fpr.Controller(three, outer={"kp": 8.0}, inner={"ks": np.full(9, 20.0)})
    np.testing.assert_array_equal(c.params["outer"]["kp"], np.full(9, 8.0))
    np.testing.assert_array_equal(c.params["outer"]["kd"], np.full(9, 4.0))  # kept from the file
    np.testing.assert_array_equal(c.params["inner"]["ks"], np.full(9, 20.0))
    assert c.table["outer"] == {"kp": 8.0, "kd": 4.0, "ki": 1.0}
    a = fpr.Controller(three, law="adaptive", adaptive={"gamma": 0.5})
    assert a.law == "adaptive" and a.params["adaptive"]["gamma"] == 0.5
    free = fpr.Controller(three, workspace=None)
    assert np.all(np.isinf(free.params["q_max"]))
    pid2 = fpr.Controller(two, outer_adaptive=None, outer_pid={"kp": 3.0, "kd": 2.0})
    assert pid2.law == "pid"
    np.testing.assert_array_equal(pid2.params["outer"]["kp"], np.full(4, 3.0))
    f = fpr.Controller(two, filter_theta={"order": 2, "cutoff_hz": 2.0}, dt=0.002)
    assert f.params["filter_theta"] == {"order": 2, "cutoff_hz": 2.0} and f.dt == 0.002


@pytest.mark.parametrize(
    "kwargs, field, words",
    [
        ({"gains": 1.0}, "controller", "gains"),
        ({"outer": {"kp": -1.0}}, "controller.outer", "positive"),
        ({"outer": {"kq": 1.0}}, "controller.outer", "kq"),
        ({"inner": {"ks": [1.0, 2.0]}}, "controller.inner.ks", "9 entries"),
        ({"law": "fuzzy"}, "controller.law", "fuzzy"),
        ({"filter": {"order": 0, "cutoff_hz": 5.0}}, "controller.filter.order", "positive integer"),
        ({"outer": {"kp": object()}}, "controller.outer.kp", "expected a number"),
        ({"dt": 0.0}, "dt", "positive"),
    ],
)
def test_override_errors(three, kwargs, field, words):
    with pytest.raises(fpr.ParameterError) as e:
        fpr.Controller(three, **kwargs)
    assert isinstance(e.value, fpr.FprError) and isinstance(e.value, ValueError)
    assert e.value.field.startswith(field), (e.value.field, str(e.value))
    assert words in str(e.value)


def test_hover_closed_form(three):
    """At a static configuration with the drones along the static forces, the command is
    every rotor at ω = sqrt(|f_i| / (4 k_t)): thrust = the weight share, no moment."""
    f = static_forces(three, Q_HOVER)
    # Vertical balance of the whole robot: Σ f_z = total mass × g (independent of J_p).
    total = three.body_masses.sum() + three.drone_masses.sum()
    assert f[:, 2].sum() == pytest.approx(total * 9.81, rel=1e-12)
    assert np.abs(f[:, :2].sum(axis=0)).max() < 1e-9
    eta = np.concatenate([hover_attitude(fi) for fi in f])
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, Q_HOVER, np.zeros(9), eta)
    omega, st = c.step(est, sp)
    assert omega.shape == (3, 4) and omega.dtype == np.float64
    np.testing.assert_allclose(st["nu_j"].reshape(3, 3), f, rtol=1e-9, atol=1e-9)
    kt = np.array([d.k_t for d in three.drones])
    expected = np.sqrt(np.linalg.norm(f, axis=1) / (4 * kt))
    np.testing.assert_allclose(omega, np.repeat(expected[:, None], 4, axis=1), rtol=1e-7)
    np.testing.assert_allclose(st["qa_desired"], eta, atol=1e-12)
    np.testing.assert_allclose(st["moment"], 0.0, atol=1e-9)
    assert not any(st[k] for k in ("invalid_input", "rotor_saturated", "setpoint_clamped"))


def test_inner_loop_alone_closed_form(three, proto):
    """``step_inner`` on the static forces (numpy's solve of ``J_pᵀ f = c_t``), the drones
    along them: every rotor at ``ω = sqrt(|f_i| / (4 k_t))``, the desired attitude the
    forces' directions, no moment — with no outer loop involved. Wrong lengths and a law
    without an inner loop are refused, naming the argument."""
    f = static_forces(three, Q_HOVER)
    eta = np.concatenate([hover_attitude(fi) for fi in f])
    c = fpr.Controller(three)
    assert c.inner_forces == 9
    est = {"q": Q_HOVER, "qd": np.zeros(9), "eta": eta, "eta_dot": np.zeros(9)}
    omega, st = c.step_inner(est, f.ravel())
    kt = np.array([d.k_t for d in three.drones])
    expected = np.sqrt(np.linalg.norm(f, axis=1) / (4 * kt))
    np.testing.assert_allclose(omega, np.repeat(expected[:, None], 4, axis=1), rtol=1e-7)
    np.testing.assert_allclose(st["qa_desired"], eta, atol=1e-12)
    np.testing.assert_allclose(st["moment"], 0.0, atol=1e-9)
    np.testing.assert_array_equal(st["nu_j"], f.ravel())
    assert not st["invalid_input"]
    with pytest.raises(fpr.DimensionError, match="forces"):
        c.step_inner(est, f.ravel()[:8])
    assert fpr.Controller(proto).inner_forces == 4
    single = fpr.Controller(fpr.Robot.load(robot_path("pelican_single")))
    assert single.inner_forces == 0
    with pytest.raises(fpr.ParameterError, match="inner loop"):
        single.step_inner({"q": np.zeros(single.robot.n_q), "qd": np.zeros(single.robot.n_q)}, [])


def test_accelerations_equal_nu_p(three):
    """Plugged into the dynamics: with the drones along ν_J, the rotor thrusts give
    M_t q̈_p + c_t = J_pᵀ R_r f_z with q̈_p = ν_p (E2.29-E2.36)."""
    q, qd = Q3, 0.3 * QD3
    q_ref = q[three.passive_indices] + 0.02 * np.arange(9) / 9
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, q, qd, np.zeros(9), q_ref=q_ref, qd_ref=np.zeros(9))
    _, st = c.step(est, sp)
    eta = np.concatenate([hover_attitude(v) for v in st["nu_j"].reshape(3, 3)])
    c.reset()
    est["eta"] = eta
    omega, st = c.step(est, sp)
    assert not st["rotor_saturated"] and not st["setpoint_clamped"]
    kt = np.array([d.k_t for d in three.drones])
    f_z = kt * (omega**2).sum(axis=1)  # thrust of each drone from its rotor speeds
    dyn = three.dynamics(q, qd, eta)
    # R_r: each drone's thrust axis, from the Bryant angles (independent of fpr).
    r_r = np.zeros((9, 3))
    for i in range(3):
        r_r[3 * i : 3 * i + 3, i] = bryant(eta[3 * i : 3 * i + 3])[:, 2]
    np.testing.assert_allclose(dyn.r_r, r_r, atol=1e-12)
    qdd = np.linalg.solve(dyn.m_t, dyn.j_p.T @ r_r @ f_z - dyn.c_t)
    np.testing.assert_allclose(qdd, st["nu_p"], rtol=1e-6, atol=1e-6)
    # ν_p is the PID law (E2.36) with the integral of one tick.
    e = q[three.passive_indices] - q_ref
    ed = qd[three.passive_indices]
    np.testing.assert_allclose(st["e_p"], e, atol=1e-15)
    np.testing.assert_allclose(st["nu_p"], -4 * e - 4 * ed - 1.0 * e * 0.001, rtol=1e-12, atol=1e-15)


def test_reset_and_state(three):
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, Q3, QD3, np.zeros(9), q_ref=Q3[three.passive_indices] + 0.1)
    w1, s1 = c.step(est, sp)
    w2, s2 = c.step(est, sp)
    assert not np.array_equal(s1["nu_p"], s2["nu_p"])  # the integrator moved
    c.reset()
    w3, s3 = c.step(est, sp)
    np.testing.assert_array_equal(w1, w3)
    np.testing.assert_array_equal(s1["nu_p"], s3["nu_p"])


def test_invalid_input_holds_command(three):
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, Q_HOVER, np.zeros(9), np.zeros(9))
    w1, _ = c.step(est, sp)
    bad = dict(est, q=np.full(9, np.nan))
    w2, st = c.step(bad, sp)
    assert st["invalid_input"] is True
    np.testing.assert_array_equal(w1, w2)
    # Before any valid tick: idle speeds.
    _, st0 = fpr.Controller(three).step(bad, sp)
    np.testing.assert_array_equal(st0["omega"], np.full((3, 4), three.drones[0].speed_min))


def test_setpoint_clamped(three):
    c = fpr.Controller(three)
    q_ref = Q_HOVER[three.passive_indices].copy()
    q_ref[6] = 0.5  # leg outside the workspace q_i <= -0.15
    _, st = c.step(*cascade_inputs(three, Q_HOVER, np.zeros(9), np.zeros(9), q_ref=q_ref))
    assert st["setpoint_clamped"] is True
    assert st["e_p"][6] == pytest.approx(Q_HOVER[6] - (-0.15))


def test_input_errors(three, two):
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, Q_HOVER, np.zeros(9), np.zeros(9))
    with pytest.raises(fpr.DimensionError) as e:
        c.step(dict(est, q=np.zeros(8)), sp)
    assert e.value.argument == "estimate.q" and e.value.got == (8,)
    with pytest.raises(fpr.ParameterError, match="estimate.eta_dot"):
        c.step({k: v for k, v in est.items() if k != "eta_dot"}, sp)
    with pytest.raises(fpr.ParameterError, match="unknown key") as e:
        c.step(est, dict(sp, qddd=np.zeros(9)))
    assert e.value.field == "setpoint.qddd"
    with pytest.raises(fpr.ParameterError, match="mapping"):
        c.step([1, 2, 3], sp)
    with pytest.raises(fpr.ParameterError, match="array of numbers"):
        c.step(dict(est, q="zeros"), sp)
    with pytest.raises(fpr.ParameterError, match="dt"):
        c.step(est, sp, dt=-1.0)
    c2 = fpr.Controller(two)
    with pytest.raises(fpr.DimensionError):
        c2.step({"q": np.zeros(10), "qd": np.zeros(10)}, {"q": np.zeros(3)})
    with pytest.raises(fpr.DimensionError):
        c2.step({"q": np.zeros(10), "qd": np.zeros(10)}, {"q": np.zeros(4), "psi": [0.0, 1.0]})


def test_two_drone_step(two):
    from conftest import Q2, QD2

    c = fpr.Controller(two)
    k = two.kinematics(Q2)
    q_x = k.joint_points[:, 1:].reshape(4)  # [y1 z1 y2 z2] of the joint points O_1, O_3
    omega, st = c.step({"q": Q2, "qd": QD2}, {"q": q_x + 0.01, "psi": 0.1})
    assert omega.shape == (2, 4)
    np.testing.assert_allclose(st["q_x"], q_x, atol=1e-12)
    np.testing.assert_allclose(st["e_x"], -0.01, atol=1e-12)
    assert st["e_psi"] == pytest.approx(Q2[two.coordinates.index("psi")] - 0.1)
    assert st["qa_desired"].shape == (4,) and st["moment"].shape == (2, 3)
    lo, hi = two.drones[0].speed_min, two.drones[0].speed_max
    assert np.all((omega >= lo) & (omega <= hi))
    kt = np.array([d.k_t for d in two.drones])
    np.testing.assert_allclose(kt * (omega**2).sum(axis=1), st["thrust"], rtol=1e-9)


def test_step_batch_equals_loop(three):
    rng = np.random.default_rng(3)
    n = 20
    q = Q3 + 0.01 * rng.standard_normal((n, 9))
    qd = 0.1 * rng.standard_normal((n, 9))
    eta = 0.05 * rng.standard_normal((n, 9))
    est = {"q": q, "qd": qd, "eta": eta, "eta_dot": np.zeros((n, 9))}
    sp = {"q": q[:, three.passive_indices] + 0.01, "psi": np.zeros((n, 3))}
    a = fpr.Controller(three)
    w, st = a.step_batch(est, sp)
    assert w.shape == (n, 3, 4) and st["nu_j"].shape == (n, 9) and st["invalid_input"].shape == (n,)
    assert st["invalid_input"].dtype == np.bool_
    b = fpr.Controller(three)
    for r in range(n):
        wr, sr = b.step({k: v[r] for k, v in est.items()}, {k: v[r] for k, v in sp.items()})
        np.testing.assert_array_equal(w[r], wr)
        np.testing.assert_array_equal(st["sigma_a"][r], sr["sigma_a"])
    # The batch advanced the controller's state like the loop did.
    np.testing.assert_array_equal(a.step({k: v[0] for k, v in est.items()}, {k: v[0] for k, v in sp.items()})[0],
                                  b.step({k: v[0] for k, v in est.items()}, {k: v[0] for k, v in sp.items()})[0])
    with pytest.raises(fpr.DimensionError):
        a.step_batch(est, dict(sp, q=sp["q"][:5]))


@pytest.mark.parametrize("robot_name", ["three_drones", "two_drones_sim"])
def test_replays_simulator(robot_name):
    """Rust-side reference: the simulator's controller saw run.*_measured and the
    reference; a fresh Controller fed the same inputs gives the same rotor commands."""
    run = fpr.simulate(robot_name, duration=0.6)
    robot = fpr.Robot.load(f"{__import__('conftest').ROBOTS}/{robot_name}.toml")
    c = fpr.Controller(robot)
    if c.kind == "cascade":
        est = {"q": run.q_measured, "qd": run.qd_measured, "eta": run.eta_measured, "eta_dot": run.eta_dot_measured}
    else:
        est = {"q": run.q_measured, "qd": run.qd_measured}
    sp = {"q": run.reference, "qd": run.reference_rate, "qdd": run.reference_accel}
    omega, st = c.step_batch(est, sp)
    np.testing.assert_array_equal(omega, run.commands)
    np.testing.assert_array_equal(st["thrust"], run.status["thrust"])


def test_status_mapping(three):
    c = fpr.Controller(three)
    est, sp = cascade_inputs(three, Q_HOVER, np.zeros(9), np.zeros(9))
    omega, st = c.step(est, sp)
    assert isinstance(st, fpr.Status)
    d = st.as_dict()
    assert list(st) == list(d) == st.keys() and len(st) == len(d) > 30
    assert "nu_j" in st and "nothing" not in st
    np.testing.assert_array_equal(st.nu_j, st["nu_j"])
    np.testing.assert_array_equal(st["omega"], omega)
    assert dict(st.items()).keys() == d.keys()
    with pytest.raises(KeyError, match="nu_j"):
        st["nothing"]
    with pytest.raises(AttributeError):
        st.nothing
    # The status is a snapshot of its tick, not a view of the controller.
    _, st2 = c.step(dict(est, q=Q3), sp)
    assert not np.array_equal(st2["nu_j"], d["nu_j"])
    np.testing.assert_array_equal(st["nu_j"], d["nu_j"])
    assert "Status(e_p, " in repr(st)


def test_two_drone_without_pivot():
    """robots/two_drones_nopivot.toml: 3 angle rows (θ, φ1, φ2) and ψ by drag moments."""
    robot = fpr.Robot.load(__import__("conftest").robot_path("two_drones_nopivot"))
    c = fpr.Controller(robot)
    assert c.kind == "two_drone"
    np.testing.assert_array_equal(c.params["inner"]["ks"], np.full(3, 20.0))
    q = [0.0, 0.01, 1.2, 0.02, -0.03, 0.4, 1.2, -0.3, 0.2]  # sequences are accepted too
    omega, st = c.step({"q": q, "qd": [0.0] * 9}, {"q": [0.0, 1.2, 0.8, 1.2]})
    assert omega.shape == (2, 4) and st["qa_desired"].shape == (3,) and st["handover"] == 0.0
    with pytest.raises(fpr.ParameterError, match="3 entries"):
        fpr.Controller(robot, inner={"ks": [1.0, 2.0, 3.0, 4.0]})
    run = fpr.simulate(robot, "two_drones_thesis", duration=1.0)
    assert run.healthy and run.error_names[6:] == ["theta", "phi1", "phi2"]
