"""The paper's figures (matplotlib; install the ``lfd[plot]`` extra).

Each function draws on a given or new :class:`matplotlib.axes.Axes` and returns it:

- :func:`demos_and_nominal`: the demonstrations with the GMR nominal path (the paper's Fig. 4a),
- :func:`reward_map`: the learnt reward as a contour map with the optimal path (Fig. 4b),
- :func:`precision_bars`: per-demo precision ``Pr`` for training and test demos (Fig. 5),
- :func:`generated_paths`: paths generated for new goals and obstacles (Fig. 7c-d).

Every function draws a 2-D view: ``axes=(0, 1)`` (x, y) by default; for a 3-D task pass
``axes=(0, 2)`` for the x-z view, and so on.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from . import _core

__all__ = [
    "demos_and_nominal",
    "animate_online",
    "reward_map",
    "reward_terms",
    "precision_bars",
    "generated_paths",
    "CLASS_COLOURS",
    "CLASS_MARKERS",
]

#: Colours of obstacle classes in every figure.
CLASS_COLOURS = {"marker": "tab:green", "cup": "tab:orange"}
#: Marker symbols of obstacle classes (figures that colour obstacles by case).
CLASS_MARKERS = {"marker": "o", "cup": "^"}

_NAMES = "xyz"


def _view(axes) -> tuple:
    a, b = (int(v) for v in axes)
    if a == b or not (0 <= a < 3 and 0 <= b < 3):
        raise ValueError(f"`axes` must be two different coordinates out of 0, 1, 2, got {axes!r}")
    return a, b


def _labels(ax, view, scale):
    unit = " [cm]" if scale == 100.0 else ""
    ax.set_xlabel(_NAMES[view[0]] + unit)
    ax.set_ylabel(_NAMES[view[1]] + unit)


def _plt(what: str = "lfd's figures need"):
    """matplotlib's pyplot on the Agg backend; ImportError saying ``what`` matplotlib when it is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(f"{what} matplotlib: pip install 'lfd[plot]'") from e
    return plt


def _axes(ax):
    if ax is not None:
        return ax
    plt = _plt()
    _, ax = plt.subplots(figsize=(6, 4.5))
    return ax


def _draw_obstacles(ax, obstacles, radius: float, seen: set, view, scale: float):
    from matplotlib.patches import Circle

    for o in obstacles:
        colour = CLASS_COLOURS.get(o.cls, "tab:purple")
        label = None if o.cls in seen else o.cls
        seen.add(o.cls)
        centre = np.asarray(o.position)[list(view)] * scale
        ax.add_patch(Circle(centre, radius * scale, color=colour, alpha=0.35, label=label, lw=0))


def demos_and_nominal(train, test, nominal, ax=None, obstacle_radius: float = 0.005, scale: float = 100.0,
                      axes=(0, 1)):
    """Demonstrations (training: red solid, test: blue dashed), their obstacles and the nominal path.

    Parameters
    ----------
    train, test : sequence of lfd.Demo
    nominal : array_like, shape (T, p)
        The GMR nominal path (black, thick).
    scale : float
        Factor from data units to plot units (default 100: metres to centimetres).
    axes : (int, int), default (0, 1)
        The coordinates drawn (a 2-D view of a 3-D task).
    """
    ax = _axes(ax)
    v = list(_view(axes))
    seen: set = set()
    for demos, style, colour, name in ((train, "-", "tab:red", "training"), (test, "--", "tab:blue", "test")):
        for i, d in enumerate(demos):
            ax.plot(*(d.points[:, v] * scale).T, style, color=colour, lw=1, label=name if i == 0 else None)
            _draw_obstacles(ax, d.obstacles, obstacle_radius, seen, v, scale)
    nominal = np.asarray(nominal)
    ax.plot(*(nominal[:, v] * scale).T, "-", color="black", lw=3, label="GMR nominal")
    ax.set_aspect("equal")
    _labels(ax, v, scale)
    ax.legend(loc="best", fontsize=8)
    return ax


def _band(nominal: np.ndarray, view, margin: float, n_along: int, n_across: int):
    """A curvilinear grid about the nominal path in a 2-D view: the planner's frame.

    Returns ``(xn, x, d)``: the nominal point of each grid node (the path linearly interpolated at
    ``n_along`` arc-length stations), the node itself (``xn`` moved by ``d`` along the in-view
    unit normal of the path, the other coordinate of a 3-D task kept) and the offsets ``d``, all
    shaped (n_across, n_along, ...). The offsets are capped below the path's smallest radius of
    curvature in the view so that the band never folds over itself.
    """
    pv = nominal[:, list(view)]
    seg = np.linalg.norm(np.diff(pv, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-12 * max(arc[-1], 1e-300)])
    arc, nom = arc[keep], nominal[keep]
    st = np.linspace(0.0, arc[-1], n_along)
    xn = np.column_stack([np.interp(st, arc, nom[:, c]) for c in range(nom.shape[1])])
    normal = _core.path_normals(np.ascontiguousarray(xn[:, list(view)]))[:, :, 0]  # the planner's
    tangent = np.column_stack([normal[:, 1], -normal[:, 0]])  # (the left normal of the unit tangent)
    dtan = np.gradient(tangent, st, axis=0)
    curv = np.abs(dtan[:, 0] * tangent[:, 1] - dtan[:, 1] * tangent[:, 0])
    reach = min(margin, 0.9 / max(float(np.max(curv[2:-2], initial=0.0)), 1e-300))
    d = np.linspace(-reach, reach, n_across)
    x = np.repeat(xn[None], n_across, axis=0)
    for k, c in enumerate(view):
        x[:, :, c] += d[:, None] * normal[None, :, k]
    return np.repeat(xn[None], n_across, axis=0), x, d


def reward_terms(reward, x, xn, obstacles):
    r"""The two terms of eq. (5) at points ``x`` (n, p) with nominal points ``xn`` (n, p).

    Returns ``(tracking, obstacle)``, each (n,): :math:`-(x - x^N)^T Q (x - x^N)` and
    :math:`-\sum_j \exp(-(x - O_j)^T R_{c(j)}^{-1} (x - O_j))`; their sum is
    :meth:`lfd.Reward.value`.
    """
    # the core's eq. (5): without obstacles, and at x^N = x (no tracking term)
    tracking = np.array([reward.value(a, b) for a, b in zip(x, xn)])
    return tracking, np.array([reward.value(a, a, obstacles) for a in x])


def reward_map(reward, nominal, obstacles, path=None, ax=None, n_grid: int = 160, margin: float = 0.03,
               scale: float = 100.0, axes=(0, 1), show: str = "total", start=None, goal=None):
    """The reward of eq. (5) as a contour map, with the optimal (MPC) path.

    The reward depends on time through the nominal point ``xN_t``. The map is drawn in the
    planner's frame: a band of offsets ``d`` (up to ``margin``) along the normal of the nominal
    path, each point compared with the nominal point it is the offset of (linearly interpolated
    between samples, so no ridges appear where the nearest sample changes). The obstacle term (at
    most 1 per obstacle) is small beside the tracking term away from the path, so
    ``show="total"`` outlines it with dashed contours at 10%, 50% and 90% of its peak, and
    ``show="obstacles"`` maps it alone.

    Parameters
    ----------
    reward : lfd.Reward
    nominal : array_like, shape (T, p)
    obstacles : sequence of lfd.Obstacle
    path : array_like, shape (T, p), optional
        The planned path to draw on top.
    axes : (int, int), default (0, 1)
        The coordinates drawn; for a 3-D task the band keeps the nominal's third coordinate
        (a slice that follows the path).
    show : {"total", "obstacles"}
    start, goal : array_like (p,), optional
        Marked with a triangle and a star.
    """
    if show not in ("total", "obstacles"):
        raise ValueError(f"`show` must be 'total' or 'obstacles', got {show!r}")
    ax = _axes(ax)
    v = _view(axes)
    nominal = np.asarray(nominal, dtype=float)
    if nominal.ndim != 2 or nominal.shape[1] <= max(v):
        raise ValueError(f"`nominal` must be (T, p) with p > {max(v)}, got shape {nominal.shape}")
    xn, x, _ = _band(nominal, v, margin, 4 * nominal.shape[0], n_grid // 2 + 1)
    shape = x.shape[:2]
    gx, gy = x[:, :, v[0]], x[:, :, v[1]]
    xn, x = xn.reshape(-1, nominal.shape[1]), x.reshape(-1, nominal.shape[1])
    tracking, obstacle = reward_terms(reward, x, xn, obstacles)
    values = obstacle if show == "obstacles" else tracking + obstacle
    cmap = "viridis_r" if show == "obstacles" else "hot"
    cs = ax.contourf(gx * scale, gy * scale, values.reshape(shape), levels=30, cmap=cmap)
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="3%", pad=0.08)  # as tall as the map
    label = "obstacle term of R(x)" if show == "obstacles" else "reward R(x)"
    ax.figure.colorbar(cs, cax=cax, label=label)
    peak = float(-obstacle.min()) if obstacle.size else 0.0
    if show == "total" and peak > 0:
        ax.contour(gx * scale, gy * scale, obstacle.reshape(shape), levels=[-0.9 * peak, -0.5 * peak,
                   -0.1 * peak], colors="deepskyblue", linestyles="--", linewidths=0.9)
        ax.plot([], [], "--", color="deepskyblue", lw=0.9, label="obstacle term 10/50/90%")
    ax.plot(*(nominal[:, list(v)] * scale).T, "--", color="black", lw=1.2, label="nominal")
    if path is not None:
        ax.plot(*(np.asarray(path)[:, list(v)] * scale).T, "-", color="cyan", lw=2, label="optimal path")
    for o in obstacles:
        colour = CLASS_COLOURS.get(o.cls, "tab:purple")
        ax.plot(*(np.asarray(o.position)[list(v)] * scale), "o", color=colour, ms=7, mec="black")
    for at, mark, c, ms, label in ((start, "^", "white", 10, "start"), (goal, "*", "yellow", 14, "goal")):
        if at is not None:
            ax.plot(*(np.asarray(at, dtype=float)[list(v)] * scale), mark, color=c, mec="black", ms=ms,
                    label=label)  # fmt: skip
    ax.set_aspect("equal")
    _labels(ax, v, scale)
    ax.legend(loc="best", fontsize=8)
    return ax


def precision_bars(pr_train: Sequence[float], pr_test: Sequence[float], ax=None):
    """Per-demo precision ``Pr = (MSE_av - MSE_R) / MSE_av * 100`` for training and test demos."""
    ax = _axes(ax)
    pr_train = np.asarray(pr_train, dtype=float)
    pr_test = np.asarray(pr_test, dtype=float)
    n = len(pr_train)
    ax.bar(np.arange(n), pr_train, color="tab:red", label="training")
    ax.bar(np.arange(n, n + len(pr_test)), pr_test, color="tab:blue", label="test")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("demonstration")
    ax.set_ylabel("Pr [%]")
    ax.set_ylim(min(0.0, float(np.min(np.r_[pr_train, pr_test], initial=0.0))) - 5, 100)
    ax.legend(loc="lower right", fontsize=8)
    return ax


def generated_paths(cases, ax=None, obstacle_radius: float = 0.005, scale: float = 100.0, axes=(0, 1)):
    """Paths generated for new goals and obstacles.

    Each case has one colour: its path (solid), its DMP nominal (dotted), its goal (square) and
    its obstacles (a disc of ``obstacle_radius`` with the class's symbol, :data:`CLASS_MARKERS`).

    Parameters
    ----------
    cases : sequence of (path, nominal, goal, obstacles)
        ``path`` (T, p) the planned path, ``nominal`` (T, p) the DMP nominal for that start and goal,
        ``goal`` (p,), ``obstacles`` a sequence of lfd.Obstacle.
    axes : (int, int), default (0, 1)
        The coordinates drawn.
    """
    from matplotlib.patches import Circle

    ax = _axes(ax)
    v = list(_view(axes))
    colours = ["tab:red", "tab:blue", "tab:purple", "tab:brown", "tab:olive", "tab:cyan"]
    classes: list = []
    for i, (path, nominal, goal, obstacles) in enumerate(cases):
        c = colours[i % len(colours)]
        ax.plot(*(np.asarray(nominal)[:, v] * scale).T, ":", color=c, lw=1)
        ax.plot(*(np.asarray(path)[:, v] * scale).T, "-", color=c, lw=2, label=f"case {i + 1}")
        ax.plot(*(np.asarray(goal)[v] * scale), "s", color=c, ms=7, mec="black")
        for o in obstacles:
            centre = np.asarray(o.position)[v] * scale
            ax.add_patch(Circle(centre, obstacle_radius * scale, color=c, alpha=0.3, lw=0))
            ax.plot(*centre, CLASS_MARKERS.get(o.cls, "D"), color=c, mec="black", ms=6)
            if o.cls not in classes:
                classes.append(o.cls)
    # legend entries without data (kept when a caller redraws the legend)
    ax.plot([], [], ls="", marker="s", color="lightgrey", mec="black", ms=7, label="goal")
    ax.plot([], [], ls=":", color="grey", label="DMP nominal")
    for cls in classes:
        ax.plot([], [], ls="", marker=CLASS_MARKERS.get(cls, "D"), color="lightgrey", mec="black", label=cls)
    ax.set_aspect("equal")
    _labels(ax, v, scale)
    ax.legend(loc="best", fontsize=8)
    return ax


def animate_online(path, nominal, obstacles, classes=None, filename=None, dt: float = 0.01, fps: int = 25,
                   scale: float = 100.0, obstacle_radius: float = 0.005):  # fmt: skip
    """An animation of an online run: the actor, the nominal path and the moving obstacles.

    Parameters
    ----------
    path : array_like (T, p)
        The actor's positions at every sample (e.g. the commands of :class:`lfd.OnlinePlanner`).
    nominal : array_like (T', p)
        The nominal path (drawn whole).
    obstacles : array_like (T, n, p)
        The obstacles' positions at every sample.
    classes : sequence of str, optional
        Each obstacle's class (colours of :data:`CLASS_COLOURS`; default ``"marker"``).
    filename : str, optional
        Write a GIF here (matplotlib's Pillow writer, ``lfd[plot]``).
    dt : float, default 0.01
        Seconds between samples (the title's clock).
    fps : int, default 25
        Frames per second of the GIF; samples are skipped to play in real time.
    scale : float, default 100
        Plot units per metre (cm).
    obstacle_radius : float, default 0.005
        Radius of the obstacle discs, metres.

    Returns
    -------
    matplotlib.animation.FuncAnimation
    """
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    x = np.asarray(path, dtype=float)[:, :2] * scale
    nom = np.asarray(nominal, dtype=float)[:, :2] * scale
    obs = np.asarray(obstacles, dtype=float)
    if obs.ndim != 3 or obs.shape[0] != x.shape[0]:
        raise ValueError(f"`obstacles` must be (T, n, p) with T = {x.shape[0]}, got shape {obs.shape}")
    obs = obs[:, :, :2] * scale
    n = obs.shape[1]
    classes = ["marker"] * n if classes is None else list(classes)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(*nom.T, "--", color="grey", lw=1.5, label="nominal")
    (trail,) = ax.plot([], [], "-", color="tab:blue", lw=2, label="actor")
    (head,) = ax.plot([], [], "o", color="tab:blue", ms=7)
    discs = []
    for j in range(n):
        colour = CLASS_COLOURS.get(classes[j], "tab:red")
        label = classes[j] if classes[j] not in classes[:j] else None
        c = plt.Circle(tuple(obs[0, j]), obstacle_radius * scale, color=colour, alpha=0.6, label=label)
        ax.add_patch(c)
        discs.append(c)
    pts = np.vstack([nom, x, obs.reshape(-1, 2)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * (hi - lo).max() + obstacle_radius * scale
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    _labels(ax, (0, 1), scale)
    ax.legend(loc="upper left", fontsize=8)
    stride = max(1, int(round(1.0 / (fps * dt))))
    frames = list(range(0, x.shape[0], stride))
    if frames[-1] != x.shape[0] - 1:
        frames.append(x.shape[0] - 1)

    def draw(i):
        trail.set_data(x[: i + 1, 0], x[: i + 1, 1])
        head.set_data([x[i, 0]], [x[i, 1]])
        for j, c in enumerate(discs):
            c.center = tuple(obs[i, j])
        ax.set_title(f"online replanning, t = {i * dt:.2f} s")
        return [trail, head, *discs]

    anim = FuncAnimation(fig, draw, frames=frames, interval=1000 / fps, blit=False)
    if filename is not None:
        anim.save(filename, writer=PillowWriter(fps=fps))
        plt.close(fig)
    return anim
