"""The paper's figures (matplotlib; install the ``lfd[plot]`` extra).

Each function draws on a given or new :class:`matplotlib.axes.Axes` and returns it:

- :func:`demos_and_nominal`: the demonstrations with the GMR nominal path (the paper's Fig. 4a),
- :func:`reward_map`: the learnt reward as a contour map with the optimal path (Fig. 4b),
- :func:`precision_bars`: per-demo precision ``Pr`` for training and test demos (Fig. 5),
- :func:`generated_paths`: paths generated for new goals and obstacles (Fig. 7c-d).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["demos_and_nominal", "reward_map", "precision_bars", "generated_paths", "CLASS_COLOURS"]

#: Colours of obstacle classes in every figure.
CLASS_COLOURS = {"marker": "tab:green", "cup": "tab:orange"}


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("lfd's figures need matplotlib: pip install 'lfd[plot]'") from e
    return plt


def _axes(ax):
    if ax is not None:
        return ax
    plt = _plt()
    _, ax = plt.subplots(figsize=(6, 4.5))
    return ax


def _draw_obstacles(ax, obstacles, radius: float, seen: set):
    from matplotlib.patches import Circle

    for o in obstacles:
        colour = CLASS_COLOURS.get(o.cls, "tab:purple")
        label = None if o.cls in seen else o.cls
        seen.add(o.cls)
        ax.add_patch(Circle(o.position[:2], radius, color=colour, alpha=0.35, label=label, lw=0))


def demos_and_nominal(train, test, nominal, ax=None, obstacle_radius: float = 0.005, scale: float = 100.0):
    """Demonstrations (training: red solid, test: blue dashed), their obstacles and the nominal path.

    Parameters
    ----------
    train, test : sequence of lfd.Demo
    nominal : array_like, shape (T, p)
        The GMR nominal path (black, thick).
    scale : float
        Factor from data units to plot units (default 100: metres to centimetres).
    """
    ax = _axes(ax)
    seen: set = set()
    for i, d in enumerate(train):
        label = "training" if i == 0 else None
        ax.plot(*(d.points[:, :2] * scale).T, "-", color="tab:red", lw=1, label=label)
        _draw_obstacles(ax, [_scaled(o, scale) for o in d.obstacles], obstacle_radius * scale, seen)
    for i, d in enumerate(test):
        ax.plot(*(d.points[:, :2] * scale).T, "--", color="tab:blue", lw=1, label="test" if i == 0 else None)
        _draw_obstacles(ax, [_scaled(o, scale) for o in d.obstacles], obstacle_radius * scale, seen)
    nominal = np.asarray(nominal)
    ax.plot(*(nominal[:, :2] * scale).T, "-", color="black", lw=3, label="GMR nominal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]" if scale == 100.0 else "x")
    ax.set_ylabel("y [cm]" if scale == 100.0 else "y")
    ax.legend(loc="best", fontsize=8)
    return ax


class _Scaled:
    __slots__ = ("position", "cls")

    def __init__(self, position, cls):
        self.position = position
        self.cls = cls


def _scaled(o, scale):
    return _Scaled(np.asarray(o.position) * scale, o.cls)


def reward_map(reward, nominal, obstacles, path=None, ax=None, n_grid: int = 160, margin: float = 0.03,
               scale: float = 100.0):
    """The reward of eq. (5) as a contour map, with the optimal (MPC) path.

    The reward depends on time through the nominal point ``xN_t``; the map evaluates each grid point
    ``x`` against the nominal point nearest to it, which is what the planner sees when it passes there.

    Parameters
    ----------
    reward : lfd.Reward
    nominal : array_like, shape (T, 2)
    obstacles : sequence of lfd.Obstacle
    path : array_like, shape (T, 2), optional
        The planned path to draw on top.
    """
    ax = _axes(ax)
    nominal = np.asarray(nominal, dtype=float)
    lo = nominal.min(axis=0) - margin
    hi = nominal.max(axis=0) + margin
    xs = np.linspace(lo[0], hi[0], n_grid)
    ys = np.linspace(lo[1], hi[1], n_grid)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    nearest = np.argmin(((pts[:, None, :] - nominal[None, :, :]) ** 2).sum(-1), axis=1)
    values = np.array([reward.value(x, nominal[k], obstacles) for x, k in zip(pts, nearest)])
    cs = ax.contourf(gx * scale, gy * scale, values.reshape(gx.shape), levels=30, cmap="hot")
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="3%", pad=0.08)  # as tall as the map
    ax.figure.colorbar(cs, cax=cax, label="reward R(x)")
    ax.plot(*(nominal * scale).T, "--", color="black", lw=1.2, label="nominal")
    if path is not None:
        ax.plot(*(np.asarray(path) * scale).T, "-", color="cyan", lw=2, label="optimal path")
    for o in obstacles:
        colour = CLASS_COLOURS.get(o.cls, "tab:purple")
        ax.plot(*(np.asarray(o.position) * scale), "o", color=colour, ms=7, mec="black")
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]" if scale == 100.0 else "x")
    ax.set_ylabel("y [cm]" if scale == 100.0 else "y")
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


def generated_paths(cases, ax=None, obstacle_radius: float = 0.005, scale: float = 100.0):
    """Paths generated for new goals and obstacles.

    Parameters
    ----------
    cases : sequence of (path, nominal, goal, obstacles)
        ``path`` (T, 2) the planned path, ``nominal`` (T, 2) the DMP nominal for that start and goal,
        ``goal`` (2,), ``obstacles`` a sequence of lfd.Obstacle.
    """
    ax = _axes(ax)
    seen: set = set()
    colours = ["tab:red", "tab:blue", "tab:purple", "tab:brown", "tab:olive", "tab:cyan"]
    for i, (path, nominal, goal, obstacles) in enumerate(cases):
        c = colours[i % len(colours)]
        ax.plot(*(np.asarray(nominal) * scale).T, ":", color=c, lw=1)
        ax.plot(*(np.asarray(path) * scale).T, "-", color=c, lw=2, label=f"case {i + 1}")
        ax.plot(*(np.asarray(goal) * scale), "s", color=c, ms=7)
        _draw_obstacles(ax, [_scaled(o, scale) for o in obstacles], obstacle_radius * scale, seen)
    ax.set_aspect("equal")
    ax.set_xlabel("x [cm]" if scale == 100.0 else "x")
    ax.set_ylabel("y [cm]" if scale == 100.0 else "y")
    ax.legend(loc="best", fontsize=8)
    return ax
