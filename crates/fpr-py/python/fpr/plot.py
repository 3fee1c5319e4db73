"""Matplotlib drawings of a robot configuration (``pip install "fpr[plot]"``).

Only this module needs matplotlib; ``import fpr`` does not import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ._fpr import ParameterError, Robot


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


_KINDS = ("errors", "trajectory", "rotors", "attitude", "thrust", "crossing")


def plot_run(run: Any, kind: str = "errors", *, figsize: tuple[float, float] | None = None) -> Any:
    """Figures of a simulated flight (:class:`fpr.Run`), in the style of the thesis.

    ``kind``:

    * ``"errors"`` — true tracking errors against time (Fig. 3.7-3.8, 4.16): one axes
      for the coordinates in metres, one for those in radians, one line per coordinate
      (label = the coordinate name of ``run.error_names``);
    * ``"trajectory"`` — each reference coordinate (dashed) and the flown one (solid)
      against time (Fig. 3.9): one axes per coordinate of ``run.reference_names``;
    * ``"rotors"`` — applied rotor speeds (solid) and commands (dotted), one axes per drone;
    * ``"attitude"`` — desired (dashed) and true (solid) drone angles (Fig. 3.10), one
      axes per drone (cascade) or per angle row (two-drone robots);
    * ``"thrust"`` — thrust of each drone after saturation and the estimates α̂;
    * ``"crossing"`` — a flight of the crossing controller (``kind = "crossing"``) through a
      singularity, in the layout of Fig. 5.11-5.14: the position errors (m), the angle
      errors (rad), each drone's demanded thrust with its feed-forward (the law's desired
      thrust), and the singularity measures — the inverse condition number ``1/κ`` of
      ``J_p``, the two blend factors (E5.12, E5.19) and the sign of ``det D``. The ticks
      where a blend factor is below 1 (the law's singular zone) are shaded on every axes.

    Returns the ``matplotlib.figure.Figure`` (no ``pyplot`` window is needed: works on
    the Agg backend). Time in s, lengths in m, angles in rad, speeds in rad/s.
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError('run.plot() needs matplotlib: pip install "fpr[plot]" (or matplotlib)') from e

    t = run.t
    if kind == "errors":
        units = list(run.error_units)
        groups = [u for u in ("m", "rad") if u in units]
        fig, axes = plt.subplots(len(groups), 1, sharex=True, figsize=figsize, squeeze=False)
        for ax, unit in zip(axes[:, 0], groups):
            for k, (name, u) in enumerate(zip(run.error_names, units)):
                if u == unit:
                    ax.plot(t, run.errors[:, k], label=name, lw=1.0)
            ax.set_ylabel(f"error ({unit})")
            ax.legend(loc="upper right", fontsize="x-small", ncol=3)
            ax.grid(True, alpha=0.3)
        title = "tracking errors"
    elif kind == "trajectory":
        names = list(run.reference_names)
        fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=figsize, squeeze=False)
        for k, (ax, name) in enumerate(zip(axes[:, 0], names)):
            if name in run.coordinates:
                flown = run.q[:, run.coordinates.index(name)]
            else:  # q_x of a two-drone robot: reference + true error
                flown = run.reference[:, k] + run.errors[:, run.error_names.index(name)]
            ax.plot(t, run.reference[:, k], "--", color="0.4", lw=1.0, label=f"{name} reference")
            ax.plot(t, flown, color="tab:blue", lw=1.2, label=name)
            unit = run.error_units[run.error_names.index(name)] if name in run.error_names else "?"
            ax.set_ylabel(f"{name} ({unit})")
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(loc="upper right", fontsize="x-small")
        title = "trajectory"
    elif kind == "rotors":
        n = run.rotor_speeds.shape[1]
        fig, axes = plt.subplots(n, 1, sharex=True, figsize=figsize, squeeze=False)
        for i, ax in enumerate(axes[:, 0]):
            for j in range(4):
                (line,) = ax.plot(t, run.rotor_speeds[:, i, j], lw=1.0, label=f"rotor {j + 1}")
                ax.plot(t, run.commands[:, i, j], ":", color=line.get_color(), lw=0.8)
            ax.set_ylabel(f"drone {i + 1} ω (rad/s)")
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(loc="upper right", fontsize="x-small", ncol=4)
        title = "rotor speeds"
    elif kind == "attitude":
        desired = run.status["qa_desired"]
        if run.controller == "cascade":
            n = desired.shape[1] // 3
            fig, axes = plt.subplots(n, 1, sharex=True, figsize=figsize, squeeze=False)
            for i, ax in enumerate(axes[:, 0]):
                for a, name in enumerate(("φ", "θ", "ψ")):
                    k = 3 * i + a
                    (line,) = ax.plot(t, run.eta[:, k], lw=1.0, label=f"{name}{i + 1}")
                    ax.plot(t, desired[:, k], "--", color=line.get_color(), lw=0.8)
                ax.set_ylabel(f"drone {i + 1} (rad)")
                ax.legend(loc="upper right", fontsize="x-small", ncol=3)
                ax.grid(True, alpha=0.3)
        else:
            rows = [n for n in run.error_names[6:]]
            fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=figsize, squeeze=False)
            for k, (ax, name) in enumerate(zip(axes[:, 0], rows)):
                true = desired[:, k] + run.errors[:, 6 + k]
                ax.plot(t, true, lw=1.0, label=name)
                ax.plot(t, desired[:, k], "--", color="0.4", lw=0.8, label=f"{name} desired")
                ax.set_ylabel(f"{name} (rad)")
                ax.grid(True, alpha=0.3)
            axes[0, 0].legend(loc="upper right", fontsize="x-small")
        title = "drone attitudes"
    elif kind == "thrust":
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=figsize, squeeze=False)
        thrust, alpha = run.status["thrust"], run.status["alpha_hat"]
        for i in range(thrust.shape[1]):
            axes[0, 0].plot(t, thrust[:, i], lw=1.0, label=f"drone {i + 1}")
            axes[1, 0].plot(t, alpha[:, i], lw=1.0, label=f"α̂{i + 1}")
        axes[0, 0].set_ylabel("thrust (N)")
        axes[1, 0].set_ylabel("α̂")
        for ax in axes[:, 0]:
            ax.legend(loc="upper right", fontsize="x-small")
            ax.grid(True, alpha=0.3)
        title = "thrusts"
    elif kind == "crossing":
        st = run.status
        if run.controller != "crossing":
            err = ParameterError(
                f"`kind` = 'crossing': the run's controller is {run.controller!r}, not the crossing law "
                '(a robot or scenario with [controller] kind = "crossing")'
            )
            err.field, err.value = "kind", "'crossing'"
            raise err
        fig, axes = plt.subplots(4, 1, sharex=True, figsize=figsize, squeeze=False)
        units = list(run.error_units)
        for ax, unit in zip(axes[:2, 0], ("m", "rad")):
            for k, (name, u) in enumerate(zip(run.error_names, units)):
                if u == unit:
                    ax.plot(t, run.errors[:, k], lw=1.0, label=name)
            ax.set_ylabel(f"error ({unit})")
            ax.legend(loc="upper right", fontsize="x-small", ncol=4)
        thrust, desired = st["thrust"], st["thrust_desired"]
        for i in range(thrust.shape[1]):
            (line,) = axes[2, 0].plot(t, thrust[:, i], lw=1.0, label=f"drone {i + 1}")
            axes[2, 0].plot(t, desired[:, i], "--", color=line.get_color(), lw=0.8, label=f"desired {i + 1}")
        axes[2, 0].set_ylabel("thrust (N)")
        axes[2, 0].legend(loc="upper right", fontsize="x-small", ncol=2)
        ax = axes[3, 0]
        ax.plot(t, st["inv_kappa"], lw=1.0, label="1/κ(J_p)")
        ax.plot(t, st["blend_projection"], lw=1.0, label="blend E5.12")
        ax.plot(t, st["blend_kinematics"], lw=1.0, label="blend E5.19")
        ax.plot(t, np.sign(st["det_d"]), ":", color="0.3", lw=0.8, label="sign det D")
        ax.set_ylabel("singularity")
        ax.legend(loc="upper right", fontsize="x-small", ncol=2)
        zone = np.minimum(st["blend_projection"], st["blend_kinematics"]) < 1.0
        for a in axes[:, 0]:
            a.grid(True, alpha=0.3)
            if zone.any():
                a.fill_between(t, 0, 1, where=zone, color="0.85", transform=a.get_xaxis_transform(), zorder=0)
        title = "singularity crossing"
    else:
        err = ParameterError(f"`kind` = {kind!r}: unknown plot kind (kinds: {', '.join(_KINDS)})")
        err.field, err.value = "kind", repr(kind)
        raise err
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(f"{run.scenario}: {title}")
    return fig


_DIRECTION_UNITS = ("N", "N", "N", "N.m", "N.m", "N.m")


def plot_identification(
    ident: Any, *, validation: bool = False, figsize: tuple[float, float] | None = None
) -> Any:
    """Measured vs predicted forces and moments of an identification (:class:`fpr.Identification`),
    in the layout of Fig. 4.11-4.14: one axes per direction (``ident.directions``: F_x, F_y,
    F_z in N, m_x, m_y, m_z in N·m, ``F_d`` at ``D``), the measured wrench (the rotors
    through the identified ``k_t``, ``k_d``, solid) and the identified model's prediction
    for the measured motion (dashed) overlaid against time, the table's relative residual
    (%, ``-`` where the rotors give nothing, e.g. F_x) in each title.

    ``validation=True``: the rows of the ``validate`` log (cross-validation, T4.4) instead
    of the identification log. Returns the ``matplotlib.figure.Figure`` (Agg is enough).
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError('ident.plot() needs matplotlib: pip install "fpr[plot]" (or matplotlib)') from e

    if validation:
        series, residuals = ident.validation_series, ident.validation
        if series is None:
            err = ParameterError("`validation` = True: the identification has no validate log")
            err.field, err.value = "validation", "True"
            raise err
    else:
        series, residuals = ident.series, ident.residuals
    t = series["time"]
    names = list(ident.directions)
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=figsize, squeeze=False)
    for k, (ax, name) in enumerate(zip(axes[:, 0], names)):
        ax.plot(t, series["measured"][:, k], color="tab:blue", lw=1.0, label="measured (rotors)")
        ax.plot(t, series["predicted"][:, k], "--", color="tab:red", lw=1.0, label="predicted (model)")
        pct = residuals["relative_pct"][k]
        pct_text = f"{pct:.2f} %" if np.isfinite(pct) else "-"
        ax.set_title(f"{name}: residual {residuals['rms'][k]:.3g} {_DIRECTION_UNITS[k]} ({pct_text})", fontsize="small")
        ax.set_ylabel(f"{name} ({_DIRECTION_UNITS[k]})")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="x-small")
    axes[-1, 0].set_xlabel("t (s)")
    which = "cross-validation" if validation else "identification"
    fig.suptitle(f"{ident.drone}: measured vs predicted wrench ({which})")
    return fig


#: The slices of Fig. 3.5: ``q_1 = π/2, π/3, π/6, 0, −π/6, −π/3, −π/2``.
FIG_3_5_Q1 = tuple(k * np.pi / 6 for k in (3, 2, 1, 0, -1, -2, -3))


def singularity_map(
    robot: Robot,
    q1: Any = FIG_3_5_Q1,
    *,
    n: int = 121,
    span: float = np.pi / 2,
) -> dict[str, Any]:
    """``det D`` (E3.8–E3.9, :attr:`fpr.Singularity.det_d`) of the three-legged platform on
    slices of its leg angles, as in Fig. 3.5: for each ``q_1`` of ``q1`` (rad), an
    ``n × n`` grid of ``q_2, q_3`` in ``[−span, span]`` (rad), the platform at the origin
    and level (``det D`` does not depend on its pose, §3.1.2). The legs are the coordinates
    named ``q1``, ``q2``, ``q3``.

    Returns ``{"q1": (k,), "q2": (n,), "q3": (n,), "det_d": (k, n, n)}`` (``det_d[s, i, j]``
    at ``q_2 = q2[i]``, ``q_3 = q3[j]``; m, unit plane normals). Raises ``ValueError`` for a
    robot without ``det D`` (not three spherical drones on revolute legs).
    """
    names = list(robot.coordinates)
    try:
        legs = [names.index(f"q{i}") for i in (1, 2, 3)]
    except ValueError:
        raise ValueError(f"{robot.name}: singularity_map needs leg coordinates q1, q2, q3 (has {names})") from None
    q1v = np.atleast_1d(np.asarray(q1, dtype=float))
    g = np.linspace(-span, span, int(n))
    a, b = np.meshgrid(g, g, indexing="ij")
    out = np.empty((q1v.size, g.size, g.size))
    for s, v in enumerate(q1v):
        qs = np.zeros((a.size, len(names)))
        qs[:, legs[0]] = v
        qs[:, legs[1]] = a.ravel()
        qs[:, legs[2]] = b.ravel()
        det = robot.singularity_batch(qs).det_d
        if det is None:
            raise ValueError(f"{robot.name}: det D is defined for three spherical drones on revolute legs only")
        out[s] = np.asarray(det).reshape(a.shape)
    return {"q1": q1v, "q2": g, "q3": g, "det_d": out}


def plot_singularities(
    robot: Robot,
    q1: Any = FIG_3_5_Q1,
    *,
    threshold: float = 5e-4,
    n: int = 121,
    figsize: tuple[float, float] | None = None,
) -> Any:
    """Fig. 3.5: the singularity locus ``|det D| < threshold`` (thesis: 5e-4) of the
    three-legged platform in the ``(q_2, q_3)`` plane, one panel per ``q_1`` of ``q1``
    (rad), over ``[−π/2, π/2]²``, with the thesis's proposed singularity-free square
    ``[−π/2, 0]²`` in red and the sign of ``det D`` shaded. Data from
    :func:`singularity_map`; the scale of ``det D`` (unit plane normals, m) is ours, the
    thesis does not give its scaling. Returns the ``matplotlib.figure.Figure``.
    """
    try:
        import matplotlib.pyplot as plt
        from matplotlib.patches import Rectangle
    except ImportError as e:
        raise ImportError('plot_singularities needs matplotlib: pip install "fpr[plot]" (or matplotlib)') from e

    m = singularity_map(robot, q1, n=n)
    k = m["q1"].size
    cols = min(k, 4)
    rows = -(-k // cols)
    fig, axes = plt.subplots(rows, cols, figsize=figsize, squeeze=False, sharex=True, sharey=True)
    ext = (m["q3"][0], m["q3"][-1], m["q2"][0], m["q2"][-1])
    for s in range(rows * cols):
        ax = axes[s // cols, s % cols]
        if s >= k:
            ax.set_visible(False)
            continue
        det = m["det_d"][s]
        ax.imshow(np.sign(det), origin="lower", extent=ext, cmap="coolwarm", alpha=0.25, vmin=-1, vmax=1)
        ax.imshow(
            np.where(np.abs(det) < threshold, 1.0, np.nan), origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1
        )
        ax.add_patch(Rectangle((-np.pi / 2, -np.pi / 2), np.pi / 2, np.pi / 2, fill=False, ec="tab:red", lw=1.5))
        ax.set_title(f"q1 = {m['q1'][s]:+.3f} rad", fontsize="small")
        if s % cols == 0:
            ax.set_ylabel("q2 (rad)")
        if s // cols == rows - 1:
            ax.set_xlabel("q3 (rad)")
    fig.suptitle(f"{robot.name}: |det D| < {threshold:g} (black), sign of det D (shade); red: [-π/2, 0]²")
    return fig


_CAMPAIGN_KINDS = ("histograms", "scatter", "failures")
_FLAGS = ("diverged", "hit_floor", "left_workspace", "failed")


def _table_columns(table: Any) -> dict[str, npt.NDArray[Any]]:
    """A campaign table's columns as numpy arrays: a ``pyarrow.Table`` (:func:`fpr.campaign`),
    a ``pandas.DataFrame`` (e.g. ``fpr campaign``'s CSV read by pandas) or a dict of columns."""
    if hasattr(table, "column_names") and hasattr(table, "column"):
        names = list(table.column_names)
        get = lambda c: table.column(c).to_pylist()  # noqa: E731
    elif isinstance(table, dict):
        names = list(table)
        get = lambda c: table[c]  # noqa: E731
    else:
        names = [str(c) for c in table.columns]
        get = lambda c: table[c]  # noqa: E731
    out = {}
    for c in names:
        v = list(get(c))
        if c in _FLAGS:
            out[c] = np.array([str(x).lower() == "true" if isinstance(x, str) else bool(x) for x in v])
        elif c == "fpr_version":
            out[c] = np.array(v, dtype=object)
        else:
            out[c] = np.array([np.nan if x is None or x == "" else float(x) for x in v], dtype=float)
    return out


def _bad(field: str, value: Any, message: str) -> ParameterError:
    err = ParameterError(f"`{field}` = {value!r}: {message}")
    err.field, err.value = field, repr(value)
    return err


def plot_campaign(
    table: Any,
    kind: str = "histograms",
    *,
    metrics: list[str] | None = None,
    against: str | None = None,
    bins: int = 20,
    figsize: tuple[float, float] | None = None,
) -> Any:
    """Figures of a Monte Carlo campaign's table (:func:`fpr.campaign`'s ``pyarrow.Table``,
    or ``fpr campaign``'s CSV read by pandas, or a dict of columns).

    ``kind``:

    * ``"histograms"`` — one histogram per metric (``metrics``, default: the ``max_``
      columns of the tracking errors), failed runs stacked in red on the others;
    * ``"scatter"`` — each metric against the dispersed parameter ``against`` (default: the
      first dispersion column), failed runs in red;
    * ``"failures"`` — the rate of each failure flag (``diverged``, ``hit_floor``,
      ``left_workspace``, ``failed``) with its binomial standard error ``√(p(1−p)/n)``.

    Returns the ``matplotlib.figure.Figure`` (Agg backend is enough).
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError('plot_campaign needs matplotlib: pip install "fpr[plot]" (or matplotlib)') from e
    cols = _table_columns(table)
    names = list(cols)
    if "fpr_version" not in cols or "simulated_s" not in cols:
        raise _bad("table", type(table).__name__, "not a campaign table (no fpr_version / simulated_s column)")
    draws = names[names.index("fpr_version") + 1 : names.index("simulated_s")]
    failed = cols["failed"]
    n = len(failed)
    if metrics is None:
        metrics = [c for c in names if c.startswith("max_")]
    for m in metrics:
        if m not in cols or m in _FLAGS or m == "fpr_version":
            raise _bad("metrics", m, f"not a numeric column of the table ({', '.join(names)})")
    if kind == "histograms":
        k = max(1, len(metrics))
        ncol = min(3, k)
        fig, axes = plt.subplots((k + ncol - 1) // ncol, ncol, figsize=figsize, squeeze=False)
        for ax, m in zip(axes.flat, metrics):
            v = cols[m]
            ok = v[~failed & np.isfinite(v)]
            bad = v[failed & np.isfinite(v)]
            ax.hist([ok, bad], bins=bins, stacked=True, color=["C0", "C3"], label=["ok", "failed"])
            ax.set_xlabel(m)
            ax.set_ylabel("runs")
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.set_visible(False)
        axes[0, 0].legend(fontsize="x-small")
        title = f"{n} runs: metrics"
    elif kind == "scatter":
        if against is None:
            if not draws:
                raise _bad("against", None, "the campaign has no dispersion column")
            against = draws[0]
        if against not in cols or against in _FLAGS or against == "fpr_version":
            raise _bad("against", against, f"not a numeric column of the table (dispersions: {', '.join(draws)})")
        x = cols[against]
        k = max(1, len(metrics))
        ncol = min(3, k)
        fig, axes = plt.subplots((k + ncol - 1) // ncol, ncol, figsize=figsize, squeeze=False)
        for ax, m in zip(axes.flat, metrics):
            y = cols[m]
            ax.scatter(x[~failed], y[~failed], s=8, color="C0", label="ok")
            ax.scatter(x[failed], y[failed], s=8, color="C3", label="failed")
            ax.set_xlabel(against)
            ax.set_ylabel(m)
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.set_visible(False)
        axes[0, 0].legend(fontsize="x-small")
        title = f"{n} runs: metrics against {against}"
    elif kind == "failures":
        fig, axes = plt.subplots(1, 1, figsize=figsize, squeeze=False)
        ax = axes[0, 0]
        p = np.array([cols[f].mean() if n else 0.0 for f in _FLAGS])
        se = np.sqrt(p * (1 - p) / max(n, 1))
        ax.bar(_FLAGS, p, yerr=se, color=["C1", "C2", "C4", "C3"], capsize=4)
        ax.set_ylabel("rate")
        ax.set_ylim(0, max(0.05, float((p + se).max()) * 1.2))
        ax.grid(True, axis="y", alpha=0.3)
        title = f"{n} runs: failure rates"
    else:
        raise _bad("kind", kind, f"unknown campaign plot kind (kinds: {', '.join(_CAMPAIGN_KINDS)})")
    fig.suptitle(title)
    return fig
