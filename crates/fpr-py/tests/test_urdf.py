"""The URDF export (``Robot.to_urdf``) read by Pinocchio against fpr's own model.

For every file of ``robots/``, ``pinocchio.buildModelFromXML`` of the export must give
fpr's mass matrix (``pin.crba``, symmetrised) and nonlinear effects
(``pin.nonLinearEffects``: Coriolis, centrifugal and gravity terms) at 100 random
states, to 1e-9 (absolute, SI units), with Pinocchio's gravity set to fpr's ``[0, 0, -g]``.

* Rigid drones (the two-drone robots): the drones are bodies of fpr's tree and the
  URDF's joints are fpr's coordinates (matched by joint name): the reference is
  :meth:`fpr.Robot.full_model` (``M``, ``c`` of E3.40).
* Spherical drones (``three_drones``): fpr models a drone on a spherical joint at its
  centre of mass by the decoupled model, in ``(q, η)`` with ``η`` the drone's absolute
  Bryant angles: ``M = blockdiag(M_t, T(η)ᵀ M_a)``, ``c = [c_t; T(η)ᵀ c_a]`` (E2.17,
  E2.22 premultiplied by ``Tᵀ``, the Lagrange form). The URDF's three revolute joints
  per drone turn by angles ``β`` relative to the leg. With ``ν = (q, β)`` and the map
  ``(q̇, η̇) = T ν̇``, ``(q̈, η̈) = T ν̈ + b``: ``M' = Tᵀ M T`` and ``c' = Tᵀ (c + M b)``,
  which Pinocchio must return. ``T`` and ``b`` come from fpr's kinematics of the legs
  (rotation, angular-velocity Jacobian and ``J̇ q̇``) and the Bryant-angle relations.

Closed loops cannot be written in URDF, but fpr's models are trees (the loader refuses
cycles), so every robot file is checked; none is skipped.
"""

import shutil
import subprocess

import numpy as np
import pinocchio as pin
import pytest

import fpr
from conftest import ROBOTS

FILES = sorted(p.stem for p in ROBOTS.glob("*.toml"))
N_STATES = 100
TOL = 1e-9


def test_every_robot_file_is_covered():
    assert {"three_drones", "two_drones_sim", "two_drones_prototype", "two_drones_nopivot"} <= set(FILES)


def bryant(eta):
    """``R = R_x(φ) R_y(θ) R_z(ψ)`` (E2.2)."""
    f, t, p = eta
    rx = np.array([[1, 0, 0], [0, np.cos(f), -np.sin(f)], [0, np.sin(f), np.cos(f)]])
    ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    rz = np.array([[np.cos(p), -np.sin(p), 0], [np.sin(p), np.cos(p), 0], [0, 0, 1]])
    return rx @ ry @ rz


def bryant_angles(r):
    return np.array([np.arctan2(-r[1, 2], r[2, 2]), np.arcsin(np.clip(r[0, 2], -1, 1)), np.arctan2(-r[0, 1], r[0, 0])])


def t_mat(eta):
    """``T(η)`` (E2.20): body angular velocity ``ω = T(η) η̇`` for Bryant angles."""
    _, t, p = eta
    return np.array(
        [[np.cos(p) * np.cos(t), np.sin(p), 0], [-np.sin(p) * np.cos(t), np.cos(p), 0], [np.sin(t), 0, 1]]
    )


def t_dot(eta, eta_d):
    _, t, p = eta
    _, td, pd = eta_d
    st, ct, sp, cp = np.sin(t), np.cos(t), np.sin(p), np.cos(p)
    return np.array(
        [
            [-sp * pd * ct - cp * st * td, cp * pd, 0],
            [-cp * pd * ct + sp * st * td, -sp * pd, 0],
            [ct * td, 0, 0],
        ]
    )


def test_t_dot_is_the_derivative_of_t():
    eta, rate, h = np.array([0.3, -0.7, 1.1]), np.array([0.4, -1.2, 0.8]), 1e-6
    fd = (t_mat(eta + h * rate) - t_mat(eta - h * rate)) / (2 * h)
    assert np.abs(fd - t_dot(eta, rate)).max() < 1e-8
    # ω = T η̇ is the body angular velocity of R(η): [ω]× = Rᵀ Ṙ.
    rd = (bryant(eta + h * rate) - bryant(eta - h * rate)) / (2 * h)
    w = bryant(eta).T @ rd
    assert np.abs(np.array([w[2, 1], w[0, 2], w[1, 0]]) - t_mat(eta) @ rate).max() < 1e-8


class PinRobot:
    """The URDF in Pinocchio, with fpr's gravity and the index of each named joint."""

    def __init__(self, robot: fpr.Robot):
        self.model = pin.buildModelFromXML(robot.to_urdf())
        self.model.gravity.linear = np.asarray(robot.gravity)
        self.data = self.model.createData()
        assert self.model.nq == self.model.nv

    def index(self, joint: str) -> int:
        jid = self.model.getJointId(joint)
        assert jid < self.model.njoints, f"no joint {joint} in the URDF"
        j = self.model.joints[jid]
        assert j.nq == 1 and j.nv == 1 and j.idx_q == j.idx_v, joint
        return j.idx_q

    def prismatic(self, joint: str) -> bool:
        return self.model.joints[self.model.getJointId(joint)].shortname().startswith("JointModelP")

    def dynamics(self, q, v):
        m = pin.crba(self.model, self.data, q).copy()
        m = np.triu(m) + np.triu(m, 1).T
        return m, pin.nonLinearEffects(self.model, self.data, q, v).copy()


def random_q(rng, p: PinRobot, names):
    """Positions in [-2, 2] m, angles in [-π, π] rad, per joint kind."""
    return np.array([rng.uniform(-2, 2) if p.prismatic(n) else rng.uniform(-np.pi, np.pi) for n in names])


def rigid_case(robot, p, rng):
    names = robot.coordinates
    idx = np.array([p.index(n) for n in names])
    assert sorted(idx) == list(range(p.model.nq))
    worst_m = worst_c = 0.0
    done = 0
    while done < N_STATES:
        q, qd = random_q(rng, p, names), rng.normal(0.0, 1.5, len(names))
        try:
            f = robot.full_model(q, qd)
        except fpr.ModelError:
            continue  # M not positive definite here (virtual-chain gimbal lock): draw again
        qp, vp = np.empty(p.model.nq), np.empty(p.model.nv)
        qp[idx], vp[idx] = q, qd
        m, c = p.dynamics(qp, vp)
        worst_m = max(worst_m, np.abs(m[np.ix_(idx, idx)] - f.m).max())
        worst_c = max(worst_c, np.abs(c[idx] - f.c).max())
        done += 1
    return worst_m, worst_c


def spherical_case(robot, p, rng):
    nq, ns = robot.n_q, robot.n_spherical
    assert list(robot.passive_indices) == list(range(nq)), "M_t must cover every coordinate"
    drones = [d for d in robot.drones if d.attachment == "spherical"]
    sph = [[f"{d.name}_sph_{a}" for a in "xyz"] for d in drones]
    names = list(robot.coordinates) + [n for s in sph for n in s]
    idx = np.array([p.index(n) for n in names])
    assert sorted(idx) == list(range(p.model.nq)) and len(idx) == nq + 3 * ns
    legs = [robot.body_names.index(d.joint_body) for d in drones]
    # The first spherical joint's frame: the world's orientation at q = 0, fixed on the leg.
    c0 = [robot.kinematics(np.zeros(nq)).rotations[k].T for k in legs]
    worst_m = worst_c = 0.0
    done = 0
    while done < N_STATES:
        q, qd = random_q(rng, p, robot.coordinates), rng.normal(0.0, 1.5, nq)
        beta = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (ns, 3))
        beta_d = rng.normal(0.0, 1.5, (ns, 3))
        kin = robot.kinematics(q, qd)
        n = nq + 3 * ns
        tm = np.zeros((n, n))  # (q̇, η̇) = tm @ (q̇, β̇)
        tm[:nq, :nq] = np.eye(nq)
        bias = np.zeros(n)  # (q̈, η̈) at (q̈, β̈) = 0
        eta, eta_d, t_eta = np.zeros((ns, 3)), np.zeros((ns, 3)), []
        for s, (d, k) in enumerate(zip(drones, legs)):
            r = kin.rotations[k] @ c0[s] @ bryant(beta[s])
            eta[s] = bryant_angles(r)
            t_eta.append(t_mat(eta[s]))
            ti = np.linalg.inv(t_eta[s])
            jw = kin.joint_jacobians[d.index][3:6]  # leg angular velocity Jacobian, world
            w_leg = kin.angular_velocities[k]
            assert np.abs(jw @ qd - w_leg).max() < 1e-12
            tb = t_mat(beta[s])
            rows = slice(nq + 3 * s, nq + 3 * s + 3)
            tm[rows, :nq] = ti @ r.T @ jw
            tm[rows, rows] = ti @ tb
            eta_d[s] = ti @ (r.T @ w_leg + tb @ beta_d[s])
            rel = r @ tb @ beta_d[s]  # relative angular velocity, world
            wdot = kin.jdot_qdot[d.index][3:6] + np.cross(w_leg, rel) + r @ t_dot(beta[s], beta_d[s]) @ beta_d[s]
            bias[rows] = ti @ (r.T @ wdot - t_dot(eta[s], eta_d[s]) @ eta_d[s])
        if min(np.cos(eta[:, 1])) < 0.2:
            continue  # too close to the Bryant-angle singularity of η: draw again
        dyn = robot.dynamics(q, qd, eta.ravel(), eta_d.ravel())
        mf = np.zeros((n, n))
        cf = np.zeros(n)
        mf[:nq, :nq], cf[:nq] = dyn.m_t, dyn.c_t
        for s, d in enumerate(drones):
            rows, a = slice(nq + 3 * s, nq + 3 * s + 3), slice(3 * s, 3 * s + 3)
            # fpr's M_a block is I T(η) (E2.22): check it is the T used here.
            assert np.abs(dyn.m_a[a, a] - d.inertia @ t_eta[s]).max() < 1e-12
            mf[rows, rows] = t_eta[s].T @ dyn.m_a[a, a]
            cf[rows] = t_eta[s].T @ dyn.c_a[a]
        m_ref = tm.T @ mf @ tm
        c_ref = tm.T @ (cf + mf @ bias)
        qp, vp = np.empty(n), np.empty(n)
        qp[idx], vp[idx] = np.concatenate([q, beta.ravel()]), np.concatenate([qd, beta_d.ravel()])
        m, c = p.dynamics(qp, vp)
        worst_m = max(worst_m, np.abs(m[np.ix_(idx, idx)] - m_ref).max())
        worst_c = max(worst_c, np.abs(c[idx] - c_ref).max())
        done += 1
    return worst_m, worst_c


@pytest.mark.parametrize("name", FILES)
def test_pinocchio_dynamics_of_the_urdf_are_fprs(name):
    robot = fpr.Robot.load(ROBOTS / f"{name}.toml")
    p = PinRobot(robot)
    total = sum(robot.body_masses) + sum(d.mass for d in robot.drones if d.attachment == "spherical")
    assert abs(pin.computeTotalMass(p.model) - total) < 1e-12
    rng = np.random.default_rng(20261215)
    kinds = set(robot.drone_attachments)
    if kinds == {"rigid"}:
        worst_m, worst_c = rigid_case(robot, p, rng)
    elif kinds == {"spherical"}:
        worst_m, worst_c = spherical_case(robot, p, rng)
    else:
        pytest.skip(f"{name}: mixed spherical and rigid drones have no whole-tree model in fpr to compare with")
    print(f"{name}: max |M_pin - M_fpr| = {worst_m:.1e}, max |nle_pin - c_fpr| = {worst_c:.1e} over {N_STATES} states")
    assert worst_m < TOL and worst_c < TOL, (worst_m, worst_c)


@pytest.mark.skipif(shutil.which("check_urdf") is None, reason="check_urdf (Debian liburdfdom-tools) not installed")
@pytest.mark.parametrize("name", FILES)
def test_check_urdf_accepts_the_export(name, tmp_path):
    # The reference parser of ROS (urdfdom); the Rust tests check the same tree rules.
    path = tmp_path / f"{name}.urdf"
    fpr.Robot.load(ROBOTS / f"{name}.toml").to_urdf(path)
    out = subprocess.run(["check_urdf", str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Successfully Parsed XML" in out.stdout and "root Link: world" in out.stdout


def test_to_urdf_writes_the_file(tmp_path, three):
    out = tmp_path / "three.urdf"
    xml = three.to_urdf(out)
    assert out.read_text() == xml == three.to_urdf()
    assert xml.startswith("<?xml") and '<robot name="three_drones">' in xml
    with pytest.raises(OSError):
        three.to_urdf(tmp_path / "missing" / "x.urdf")


def test_a_name_clash_is_a_model_error():
    text = (ROBOTS / "three_drones.toml").read_text()
    # Body B1 renamed D2: the spherical drone D2's link has that name.
    text = text.replace('name = "B1"', 'name = "D2"').replace('body = "B1"', 'body = "D2"').replace('ant = "B1"', 'ant = "D2"')
    robot = fpr.Robot.loads(text, "clash.toml")
    with pytest.raises(fpr.ModelError, match="two links would be named `D2`"):
        robot.to_urdf()
