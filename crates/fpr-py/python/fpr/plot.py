"""Matplotlib drawings of a robot configuration (``pip install "fpr[plot]"``).

Only this module needs matplotlib; ``import fpr`` does not import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ._fpr import Robot


def _bryant(eta: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``R_x(φ) R_y(θ) R_z(ψ)`` (chapter 2 convention)."""
    (cx, cy, cz), (sx, sy, sz) = np.cos(eta), np.sin(eta)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    out: npt.NDArray[np.float64] = rx @ ry @ rz
    return out


def draw(
    robot: Robot,
    q: npt.ArrayLike,
    eta: npt.ArrayLike | None = None,
    ax: Any = None,
    **line: Any,
) -> Any:
    """Draws the robot at configuration ``q`` on 3-D axes (``mpl_toolkits.mplot3d``;
    created if ``ax`` is None).

    Links join each body-frame origin to its antecedent's (segments between massless
    virtual bodies are left out), and each drone's joint point ``O_i`` (red) to the
    origin of the body carrying it and to the rotor-cross centre; drones are drawn as
    their rotor crosses (spherical drones at ``O_i`` with Bryant
    angles ``eta``, ``(3 n_s,)``, default level). ``line`` is passed to ``ax.plot``.
    Returns the axes. Units: m; world frame ``z`` up.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        ax = plt.figure().add_subplot(projection="3d")
    k = robot.kinematics(q)
    style = {"color": "0.2", "lw": 2.0, **line}
    for b, parent in enumerate(robot.body_parents):
        if parent is None or robot.body_masses[b] == 0 and robot.body_masses[parent] == 0:
            continue
        seg = np.array([k.positions[parent], k.positions[b]])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **style)
    eta_v = np.zeros(3 * robot.n_spherical) if eta is None else np.asarray(eta, dtype=float)
    s = 0
    for i, drone in enumerate(robot.drones):
        if drone.attachment == "spherical":
            rot, origin = _bryant(eta_v[3 * s : 3 * s + 3]), k.joint_points[i]
            s += 1
        else:
            rot, origin = k.rotor_rotations[i], k.rotor_origins[i]
        b = robot.body_names.index(drone.joint_body)
        for seg in (np.array([k.positions[b], k.joint_points[i]]), np.array([k.joint_points[i], origin])):
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], **style)
        rotors = origin + drone.rotor_positions @ rot.T
        for a, b in ((0, 1), (2, 3)):  # rotors 1-2 and 3-4 face each other across D
            ax.plot(*np.array([rotors[a], rotors[b]]).T, color="tab:blue", lw=1.5)
        ax.scatter(*rotors.T, color="tab:blue", s=12)
        ax.scatter(*k.joint_points[i], color="tab:red", s=15)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return ax
