"""Singularity measures: det D (E3.8–E3.9) and the singular values of J_p."""

import numpy as np
import pytest

from conftest import Q3, sample_state


def det_d_numpy(robot, q):
    k = robot.kinematics(q)
    d = np.zeros((4, 4))
    o = k.joint_points
    for i, drone in enumerate(robot.drones):
        b = robot.body_names.index(drone.joint_body)
        n = np.cross(o[i] - k.positions[b], k.rotations[b][:, 2])
        n /= np.linalg.norm(n)
        d[i] = [*n, -n @ o[i]]
    n4 = np.cross(o[1] - o[0], o[2] - o[0])
    n4 /= np.linalg.norm(n4)
    d[3] = [*n4, -n4 @ o[0]]
    return np.linalg.det(d)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_det_d(three, seed):
    q, _ = sample_state(three, seed)
    s = three.singularity(q)
    assert isinstance(s.det_d, float)
    assert s.det_d == pytest.approx(det_d_numpy(three, q), rel=1e-9, abs=1e-12)


def test_det_d_invariant_under_platform_translation(three):
    q = Q3.copy()
    a = three.singularity(q).det_d
    q[:3] += [1.0, -2.0, 0.5]
    assert three.singularity(q).det_d == pytest.approx(a, rel=1e-9)


def test_det_d_undefined_for_two_drones(two):
    assert two.singularity(sample_state(two)[0]).det_d is None
    assert two.singularity_batch(np.tile(sample_state(two)[0], (2, 1))).det_d is None


@pytest.mark.parametrize("seed", [0, 1])
def test_jp_singular_values(any_robot, seed):
    r = any_robot
    q, _ = sample_state(r, seed)
    s = r.singularity(q)
    j_p = r.dynamics(q, np.zeros(r.n_q)).j_p
    sv = np.linalg.svd(j_p, compute_uv=False)
    np.testing.assert_allclose(s.jp_singular_values, sv, rtol=1e-9, atol=1e-12)
    assert s.jp_condition == pytest.approx(sv[0] / sv[-1], rel=1e-8)
    assert np.linalg.norm(s.jp_kernel) == pytest.approx(1.0)
    assert np.linalg.norm(j_p @ s.jp_kernel) == pytest.approx(sv[-1], rel=1e-7, abs=1e-12)


def test_parallel_singularity_of_two_drones(two):
    """Arms aligned (q2 = 0): J_p loses rank, the condition number blows up (§3.2.3)."""
    q, _ = sample_state(two)
    q[6] = 0.0
    s = two.singularity(q)
    assert s.jp_singular_values[-1] < 1e-9 * s.jp_singular_values[0]
    assert s.jp_condition > 1e9


def test_singularity_map_is_fig_3_5(three, two):
    """Fig. 3.5 (§3.1.2): ``det D`` on slices of the leg angles. Checked against the numpy
    ``det D`` above at sampled cells; then the thesis's reading of the figure: inside the
    square ``[−π/2, 0]²`` of the negative ``q_1`` slices ``|det D|`` stays above the
    figure's threshold 5e-4 (away from ``q_i = 0``, where the legs lie in the platform plane
    and every ``det D`` vanishes), and reaching the all-positive legs from it crosses
    ``det D = 0`` (§3.1.2: "un changement de configuration … nécessite de traverser une
    singularité")."""
    from fpr.plot import FIG_3_5_Q1, singularity_map

    m = singularity_map(three, n=61)
    assert m["det_d"].shape == (7, 61, 61) and np.allclose(m["q1"], FIG_3_5_Q1)
    names = list(three.coordinates)
    rng = np.random.default_rng(5)
    for _ in range(12):
        s, i, j = rng.integers(7), rng.integers(61), rng.integers(61)
        q = np.zeros(len(names))
        q[names.index("q1")], q[names.index("q2")], q[names.index("q3")] = m["q1"][s], m["q2"][i], m["q3"][j]
        assert m["det_d"][s, i, j] == pytest.approx(det_d_numpy(three, q), rel=1e-9, abs=1e-12)
    g = m["q2"]
    inner = (g >= -np.pi / 2) & (g <= -0.25)
    for s, v in enumerate(m["q1"]):
        if -np.pi / 2 <= v <= -0.25:
            block = np.abs(m["det_d"][s][np.ix_(inner, inner)])
            assert block.min() > 5e-4, f"q1 = {v}: min |det D| {block.min():.2e} inside the square"
    neg = singularity_map(three, [-np.pi / 4], n=3, span=np.pi / 4)["det_d"][0, 0, 0]
    pos = singularity_map(three, [np.pi / 4], n=3, span=np.pi / 4)["det_d"][0, -1, -1]
    assert neg * pos < 0, f"det D {neg} at q = -π/4 (all legs), {pos} at +π/4"
    with pytest.raises(ValueError):
        singularity_map(two)


def test_plot_singularities(three):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from fpr.plot import plot_singularities

    fig = plot_singularities(three, n=41)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 7 and all(len(ax.images) == 2 and len(ax.patches) == 1 for ax in shown)
