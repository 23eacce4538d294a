r"""Seeded generators of the paper's two experiments (section V), in metres.

The paper's data is not public; these generators rebuild its two experiments with a known ground
truth, so that the emulate tier (the reward, the MPC and the inverse optimal control) can be checked
against it.

- :func:`corridor`: the da Vinci pick and place. A gently curved path 26 cm long (a bend of 6 mm),
  running along x between two walls (offset bounds of the MPC, :math:`\pm 20` mm about the nominal
  path), one obstacle of class ``marker`` per demo near the middle of the path. Ground truth
  :math:`Q = \mathrm{diag}(200, 200)`, :math:`R_{marker}^{-1} = \mathrm{diag}(475.8, 8576.3)`
  (the values the paper learnt). 12 demos of 120 samples, 8 for training and 4 for testing.
- :func:`sweep`: the UR5 sweeping into a dustpan. A parabola about 36 cm long from the start to the
  dustpan, classes ``marker`` (keep far: :math:`R^{-1} = \mathrm{diag}(500, 700)`) and ``cup``
  (may pass closer: :math:`\mathrm{diag}(2500, 3500)`), :math:`Q = \mathrm{diag}(200, 200)`, one or
  two obstacles per demo, 12 demos of 150 samples; the test environments have a moved dustpan
  (goal) and new obstacles.

Every demo is the closed-loop MPC path with the true reward around the true nominal path
(:func:`lfd.plan`), plus human-like noise: smooth, time-correlated noise (white noise through a
Gaussian filter of standard deviation T/15 samples) whose RMS distance from the clean path is
drawn per demo in ``[0.5, 1.5] * noise`` (1 to 3 mm by default), and a constant offset of the
whole demo (standard deviation ``0.25 * noise`` per coordinate, 0.5 mm by default).
``noise=0`` gives the exact model paths. With ``mismatch=True`` the demos do not come from the
model: each obstacle causes a smooth detour with a class-specific clearance and length (a
compactly supported bump, not the model's Gaussian response), in the same layouts.

Obstacle layouts are drawn at random and rejected when the true path is ill-posed there:

- a *side switch*: the offset jumps by more than 5 mm in one step (the largest step along the
  nominal paths is about 3 mm),
- a near-*bifurcation*: moving every obstacle by 1 mm along the path's normal (either way) moves
  the path by more than 4 mm somewhere (the chosen side is not stable),
- no *return*: the path has not come back to within 0.25 mm of the nominal at the end.

Layouts, noise and goals come from independent streams of ``numpy.random.SeedSequence(seed)``:
changing ``noise`` or ``mismatch`` does not move the obstacles. Everything is deterministic.

Why these sizes. With the corridor's truth, an obstacle on the path makes the nominal point a
maximum of the cost along the normal wherever :math:`r_x\,\Delta x^2 < \ln(r_y / q_y)`, that is
within :math:`|\Delta x| < 8.9` cm of it (the paper's "about 9 cm"), and the clearance is about
2 cm. Beyond that radius the path still responds linearly to the obstacle's tail: it takes about
12 cm to come back within 0.25 mm. Hence 26 cm, with the obstacles between 44% and 52% of the
arc length, so that every path leaves the start without a kink and is back on the nominal before
the goal. The sides alternate from demo to demo so that the average of the demos (the GMR
nominal) stays within a few mm of the true nominal path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import _core
from ..demo import Demo, Obstacle
from ..errors import ConvergenceError
from ..mpc import MPC, Reward, path_normals, plan_batch

__all__ = ["Scenario", "corridor", "sweep", "reach3d", "time_profile", "goal_scaled", "MovingScenario",
           "conveyor", "online_path"]

# Acceptance of an obstacle layout (metres).
_JUMP_TOL = 5.0e-3
_FLIP_SHIFT = 3.0e-3
_FLIP_TOL = 8.0e-3
_RETURN_TOL = 0.25e-3
_MAX_ROUNDS = 50

#: Ground truth of the corridor (the paper's learnt values).
CORRIDOR_Q = (200.0, 200.0)
CORRIDOR_R_INV = {"marker": (475.8, 8576.3)}
#: Ground truth of the sweep.
SWEEP_Q = (200.0, 200.0)
SWEEP_R_INV = {"marker": (500.0, 700.0), "cup": (2500.0, 3500.0)}
#: Ground truth of the 3-D reach.
REACH3D_Q = (200.0, 200.0, 200.0)
REACH3D_R_INV = {"marker": (500.0, 700.0, 600.0)}
#: The sweep's obstacle patterns ((class, side), ...) in the order of the training demos: every class
#: on both sides, alone and paired (so that the demos' average stays near the nominal path).
_SWEEP_PATTERNS = (
    (("marker", 1.0),),
    (("marker", -1.0),),
    (("cup", 1.0),),
    (("cup", -1.0),),
    (("marker", 1.0), ("cup", -1.0)),
    (("marker", -1.0), ("cup", 1.0)),
    (("cup", 1.0), ("marker", -1.0)),
    (("cup", -1.0), ("marker", 1.0)),
)
#: The patterns of the four test environments (cycled beyond four).
_SWEEP_TEST_ORDER = (0, 3, 5, 6)
#: Mismatch mode: (clearance, half-length along the path) of each class's detour, metres.
CORRIDOR_DETOUR = {"marker": (0.020, 0.075)}
SWEEP_DETOUR = {"marker": (0.045, 0.070), "cup": (0.028, 0.050)}
REACH3D_DETOUR = {"marker": (0.040, 0.070)}


@dataclass(frozen=True)
class Scenario:
    """A generated experiment: demos, the ground truth that made them and the settings used.

    Attributes
    ----------
    name : str
        ``"corridor"``, ``"sweep"`` or ``"reach3d"``.
    train, test : tuple of lfd.Demo
        The demonstrations (points (T, p) and obstacles), all with the same T (in ``reach3d``
        each demo has its own length, see :func:`reach3d`).
    nominal : numpy.ndarray, shape (T, p)
        The true nominal path of the training environments.
    test_nominals : tuple of numpy.ndarray (T, p)
        The true nominal path of each test environment (the moved goal in the sweep; the same as
        ``nominal`` in the corridor).
    reward : lfd.Reward or None
        The true reward; ``None`` with ``mismatch=True`` (the demos do not come from the model).
    mpc : lfd.MPC
        The MPC settings the demos were planned with (the walls of the corridor as offset bounds).
    classes : tuple of str
        The obstacle classes, in the order of the reward's theta.
    train_paths, test_paths : tuple of numpy.ndarray (T, p)
        The noise-free paths (the model's, or the detours with ``mismatch=True``), sampled as the
        matching demo is.
    start, goal : numpy.ndarray, shape (p,)
        Start and goal of the training nominal path.
    test_goals : tuple of numpy.ndarray (p,)
        The goal of each test environment.
    metadata : dict
        Seed, noise level, sizes, per-demo noise RMS and offsets, rejected layouts, acceptance
        tolerances and the geometry constants.
    """

    name: str
    train: tuple
    test: tuple
    nominal: np.ndarray
    test_nominals: tuple
    reward: object
    mpc: object
    classes: tuple
    train_paths: tuple
    test_paths: tuple
    start: np.ndarray
    goal: np.ndarray
    test_goals: tuple
    metadata: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples T of every demo."""
        return int(self.nominal.shape[0])

    def environments(self, which: str = "train") -> list:
        """The obstacle lists of the ``"train"`` or ``"test"`` demos."""
        demos = self._pick(which)
        return [list(d.obstacles) for d in demos]

    def _pick(self, which: str) -> tuple:
        if which == "train":
            return self.train
        if which == "test":
            return self.test
        raise ValueError(f"`which` must be 'train' or 'test', got {which!r}")


def time_profile(n_samples: int) -> np.ndarray:
    r"""The progress :math:`h(\tau) = \tau - \sin(2 \pi \tau) / (4 \pi)` at T equally spaced times.

    The speed along the path, :math:`h'(\tau) = 1 - \cos(2 \pi \tau) / 2`, goes smoothly from half
    the mean at both ends to 1.5 times the mean in the middle (a human-like bell-shaped profile
    that never stops, so consecutive samples never coincide).
    """
    tau = np.linspace(0.0, 1.0, int(n_samples))
    return tau - np.sin(2.0 * np.pi * tau) / (4.0 * np.pi)


def goal_scaled(path, goal) -> np.ndarray:
    r"""Carry a path to a new goal by scaling each coordinate's displacement from the start.

    :math:`y(t) = y_0 + (g' - y_0) \oslash (g - y_0) \odot (y(t) - y_0)`, which is exactly what a
    discrete movement primitive (DMP) does to a trajectory when only its goal changes. The sweep's
    test nominal paths are made this way from the training nominal path.

    Parameters
    ----------
    path : array_like, shape (T, p)
    goal : array_like, shape (p,)
        The new goal; every coordinate of ``path[-1] - path[0]`` must be nonzero.
    """
    y = np.asarray(path, dtype=float)
    g = np.asarray(goal, dtype=float).reshape(-1)
    if y.ndim != 2 or g.shape != (y.shape[1],):
        raise ValueError(f"`path` (T, p) and `goal` (p,) do not match: {y.shape}, {g.shape}")
    span = y[-1] - y[0]
    if np.any(np.abs(span) < 1e-12):
        raise ValueError("`path` has a coordinate with the same start and end: cannot scale it to a goal")
    return y[0] + (g - y[0]) / span * (y - y[0])


def _left_normals(path: np.ndarray) -> np.ndarray:
    """Unit left normals (T, 2) of a 2-D path: the core's frame (:func:`lfd.path_normals`)."""
    return path_normals(path)[:, :, 0]


def _xy_normals(path: np.ndarray) -> np.ndarray:
    """Unit horizontal normals (T, 3): the left normal of the xy projection, zero z (3-D paths)."""
    return np.column_stack([_left_normals(path[:, :2]), np.zeros(len(path))])


def _arc_length(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _smooth_noise(rng: np.random.Generator, n: int, p: int, rms: float, corr: float) -> np.ndarray:
    """Gaussian-filtered white noise (n, p) of zero mean and RMS norm ``rms`` (``rms / sqrt(p)`` per
    coordinate)."""
    if rms <= 0.0:
        return np.zeros((n, p))
    half = int(np.ceil(4.0 * corr))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / corr) ** 2)
    white = rng.standard_normal((n + 2 * half, p))
    out = np.column_stack([np.convolve(white[:, j], k, mode="valid") for j in range(p)])
    out -= out.mean(axis=0)
    out *= (rms / np.sqrt(p)) / np.sqrt(np.mean(out**2, axis=0))
    return out


@dataclass
class _Layout:
    obstacles: list  # [Obstacle]
    anchors: list  # [(index, signed normal offset)]


def _place(nominal: np.ndarray, normals: np.ndarray, spec: list) -> _Layout:
    """Obstacles at nominal[idx] + o * normal[idx] for (cls, idx, o) in spec."""
    obs, anchors = [], []
    for cls, idx, o in spec:
        obs.append(Obstacle(nominal[idx] + o * normals[idx], cls))
        anchors.append((idx, o))
    return _Layout(obs, anchors)


def _shifted(layout: _Layout, normals: np.ndarray, delta: float) -> list:
    return [
        Obstacle(o.position + delta * normals[idx], o.cls)
        for o, (idx, _) in zip(layout.obstacles, layout.anchors)
    ]


def _plans(nominals: list, envs: list, reward, mpc) -> list:
    return plan_batch(nominals, envs, reward, mpc)


def _accept(plan, plus, minus, nominal) -> tuple:
    d = np.asarray(plan.offsets)
    path = np.asarray(plan.path)
    jump = float(np.max(np.abs(np.diff(d, axis=0)))) if d.shape[0] > 1 else 0.0
    flip = max(
        float(np.max(np.linalg.norm(np.asarray(plus.path) - path, axis=1))),
        float(np.max(np.linalg.norm(np.asarray(minus.path) - path, axis=1))),
    )
    ret = float(np.linalg.norm(path[-1] - nominal[-1]))
    if jump > _JUMP_TOL:
        return False, "side switch"
    if flip > _FLIP_TOL:
        return False, "bifurcation"
    if ret > _RETURN_TOL:
        return False, "no return"
    return True, ""


def _generate_layouts(slots: list, reward, mpc, rejected: dict) -> list:
    """Draw and check layouts, in rounds over the still-open slots (deterministic).

    ``slots`` holds (nominal, normals, draw) with ``draw()`` -> spec of a candidate layout.
    Returns per slot (layout, plan).
    """
    out: list = [None] * len(slots)
    open_ = list(range(len(slots)))
    for _ in range(_MAX_ROUNDS):
        if not open_:
            break
        cands = [(i, _place(slots[i][0], slots[i][1], slots[i][2]())) for i in open_]
        noms, envs = [], []
        for i, lay in cands:
            nom, nrm = slots[i][0], slots[i][1]
            noms += [nom, nom, nom]
            envs += [lay.obstacles, _shifted(lay, nrm, _FLIP_SHIFT), _shifted(lay, nrm, -_FLIP_SHIFT)]
        plans = _plans(noms, envs, reward, mpc)
        still = []
        for k, (i, lay) in enumerate(cands):
            ok, why = _accept(plans[3 * k], plans[3 * k + 1], plans[3 * k + 2], slots[i][0])
            if ok:
                out[i] = (lay, plans[3 * k])
            else:
                rejected[why] = rejected.get(why, 0) + 1
                still.append(i)
        open_ = still
    if open_:
        raise ConvergenceError(
            f"no acceptable obstacle layout found for {len(open_)} demos; widen the ranges"
        )
    return out


def _detour(nominal: np.ndarray, normals: np.ndarray, layout: _Layout, table: dict, walls) -> np.ndarray:
    """Mismatch mode: the nominal plus a smooth bump away from each obstacle (not the model)."""
    s = _arc_length(nominal)
    d = np.zeros(nominal.shape[0])
    for o, (idx, off) in zip(layout.obstacles, layout.anchors):
        clearance, half = table[o.cls]
        amp = max(0.0, clearance - abs(off))
        side = -1.0 if off > 0 else 1.0
        u = (s - s[idx]) / half
        bump = np.where(np.abs(u) < 1.0, (1.0 - u**2) ** 3, 0.0)
        d += side * amp * bump
    if walls is not None:
        d = np.clip(d, walls[0], walls[1])
    return nominal + d[:, None] * normals


def _check_common(seed, n_train, n_test, n_samples, noise):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")
    for name, v, lo in (("n_train", n_train, 1), ("n_test", n_test, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}")
    if (
        isinstance(n_samples, bool)
        or not isinstance(n_samples, (int, np.integer))
        or not 100 <= n_samples <= 400
    ):
        raise ValueError(f"`n_samples` must be an integer in [100, 400], got {n_samples!r}")
    if not np.isfinite(noise) or not 0.0 <= float(noise) <= 0.01:
        raise ValueError(f"`noise` must be in [0, 0.01] metres, got {noise!r}")


def _noisy(rng: np.random.Generator, clean: np.ndarray, noise: float, n_samples: int):
    rms = float(rng.uniform(0.5, 1.5) * noise)
    offset = rng.normal(0.0, 0.25 * noise, size=clean.shape[1]) if noise > 0 else np.zeros(clean.shape[1])
    pts = clean + _smooth_noise(rng, clean.shape[0], clean.shape[1], rms, corr=n_samples / 15.0) + offset
    return pts, rms, offset


def _finish(name, seed, noise, mismatch, reward, mpc, classes, slots, n_train, walls, detour_table,
            start, extra, lengths=None) -> Scenario:  # fmt: skip
    """The scenario of a builder's ``slots`` (nominal, normals, draw; see
    :func:`_generate_layouts`): the layouts, the demos (planned or detoured, resampled to
    ``lengths``, noisy) and the metadata."""
    rejected: dict = {}
    slots_out = _generate_layouts(slots, reward, mpc, rejected)
    nominals = [slot[0] for slot in slots]
    noise_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
    n_samples = nominals[0].shape[0]
    demos, cleans, rmss, offs = [], [], [], []
    for k, ((lay, plan), nom) in enumerate(zip(slots_out, nominals)):
        normals = _left_normals(nom) if nom.shape[1] == 2 else _xy_normals(nom)
        if mismatch:
            clean = _detour(nom, normals, lay, detour_table, walls)
        else:
            clean = np.array(plan.path, dtype=float)
        if lengths is not None:
            clean = _core.resample(np.ascontiguousarray(clean), lengths[k])  # the library's resampling
        pts, rms, off = _noisy(noise_rng, clean, float(noise), clean.shape[0])
        demos.append(Demo(pts, lay.obstacles))
        clean.setflags(write=False)
        cleans.append(clean)
        rmss.append(rms)
        offs.append(off)
    for nom in nominals:
        nom.setflags(write=False)
    meta = {
        "seed": int(seed),
        "noise": float(noise),
        "mismatch": bool(mismatch),
        "n_samples": int(n_samples),
        "demo_lengths": None if lengths is None else np.array(lengths, dtype=int),
        "noise_rms": np.array(rmss),
        "demo_offsets": np.array(offs),
        "rejected_layouts": dict(rejected),
        "acceptance": {
            "jump_tol": _JUMP_TOL,
            "flip_shift": _FLIP_SHIFT,
            "flip_tol": _FLIP_TOL,
            "return_tol": _RETURN_TOL,
        },
        "walls": walls,
        "detour": dict(detour_table) if mismatch else None,
        "true_theta": None if reward is None else np.asarray(reward.theta, dtype=float),
        **extra,
    }
    return Scenario(
        name=name,
        train=tuple(demos[:n_train]),
        test=tuple(demos[n_train:]),
        nominal=nominals[0],
        test_nominals=tuple(nominals[n_train:]),
        reward=None if mismatch else reward,
        mpc=mpc,
        classes=tuple(classes),
        train_paths=tuple(cleans[:n_train]),
        test_paths=tuple(cleans[n_train:]),
        start=np.array(start, dtype=float),
        goal=np.array(nominals[0][-1], dtype=float),
        test_goals=tuple(np.array(n[-1], dtype=float) for n in nominals[n_train:]),
        metadata=meta,
    )


def corridor(
    seed: int = 0,
    *,
    n_train: int = 8,
    n_test: int = 4,
    n_samples: int = 120,
    noise: float = 0.002,
    mismatch: bool = False,
    length: float = 0.26,
    bend: float = 0.006,
    walls: float = 0.02,
) -> Scenario:
    r"""The da Vinci pick-and-place corridor (the paper's first experiment).

    Nominal path :math:`x^N(\tau) = (L\,h(\tau),\; b \sin(\pi h(\tau)))` with :math:`h` the
    :func:`time_profile`, :math:`L` = ``length``, :math:`b` = ``bend``. Walls: offset bounds
    :math:`\pm` ``walls`` along the path's normal (``lfd.MPC(d_bounds=(-walls, walls))``, lag 0.5,
    horizon 10). One ``marker`` per demo, anchored at the nominal sample nearest to a uniform
    fraction in [0.44, 0.52] of the arc length, offset along the normal by 4 to 14 mm; the side
    alternates from demo to demo (half of the training demos and half of the test demos on each
    side, so that their average stays near the nominal path).

    Parameters
    ----------
    seed : int, default 0
    n_train, n_test : int, default 8 and 4
    n_samples : int, default 120
        T, the same for every demo (100 to 400).
    noise : float, default 0.002
        Scale of the human-like noise in metres (smooth noise of RMS norm ``[0.5, 1.5] * noise``
        per demo, whole-demo offset of standard deviation ``0.25 * noise`` per coordinate); 0 for
        exact model paths.
    mismatch : bool, default False
        Demos from a smooth detour of clearance 20 mm and half-length 7.5 cm instead of the model.
    length, bend, walls : float, default 0.26, 0.006, 0.02
        Path length along x, the bend's amplitude and the wall half-width, metres.

    Returns
    -------
    Scenario
    """
    _check_common(seed, n_train, n_test, n_samples, noise)
    for name, v, lo, hi in (
        ("length", length, 0.15, 0.5),
        ("bend", bend, 0.0, 0.03),
        ("walls", walls, 0.015, 0.1),
    ):
        if not np.isfinite(v) or not lo <= float(v) <= hi:
            raise ValueError(f"`{name}` must be in [{lo}, {hi}], got {v!r}")
    T = int(n_samples)
    h = time_profile(T)
    nominal = np.column_stack([length * h, bend * np.sin(np.pi * h)])
    normals = _left_normals(nominal)
    reward = Reward(Q=list(CORRIDOR_Q), R_inv={k: list(v) for k, v in CORRIDOR_R_INV.items()})
    wall_bounds = (-float(walls), float(walls))
    mpc = MPC(horizon=10, lag=0.5, d_bounds=wall_bounds)
    layout_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))

    arc = _arc_length(nominal)
    arc /= arc[-1]

    def drawer(i: int):
        side = 1.0 if i % 2 == 0 else -1.0

        def draw():
            idx = int(np.argmin(np.abs(arc - layout_rng.uniform(0.44, 0.52))))
            return [("marker", idx, side * layout_rng.uniform(0.004, 0.014))]

        return draw

    n = n_train + n_test
    slots = [(nominal, normals, drawer(i)) for i in range(n)]
    return _finish(
        "corridor", seed, noise, mismatch, reward, mpc, ["marker"], slots, n_train,
        wall_bounds, CORRIDOR_DETOUR, nominal[0],
        {"length": float(length), "bend": float(bend)},
    )  # fmt: skip


def sweep(
    seed: int = 0,
    *,
    n_train: int = 8,
    n_test: int = 4,
    n_samples: int = 150,
    noise: float = 0.002,
    mismatch: bool = False,
    goal: Optional[tuple] = (0.34, 0.11),
    goal_shift: tuple = (0.03, 0.03),
) -> Scenario:
    r"""The UR5 sweep into a dustpan (the paper's second experiment).

    Nominal path from the start (0, 0) to the dustpan g: :math:`x^N(\tau) = g \odot (h(\tau),
    h(\tau)^2)` (a parabola leaving along x), with :math:`h` the :func:`time_profile`. MPC: lag 0.5,
    horizon 10, no bounds. Classes ``marker`` (keep far) and ``cup`` (may pass closer). The training
    demos cycle through eight patterns: each class alone on either side of the path (anchored
    between 38% and 62% of the samples), and the four ordered pairs of one marker and one cup on
    opposite sides (at 34-42% and 60-68%); the test environments use one marker, one cup and two
    pairs. Offsets along the normal of 8 to 28 mm (marker) and 5 to 20 mm (cup). The test
    environments move the dustpan by up to ``goal_shift`` in x and y (their nominal is
    :func:`goal_scaled`) and have new obstacles.

    Parameters
    ----------
    seed : int, default 0
    n_train, n_test : int, default 8 and 4
    n_samples : int, default 150
    noise : float, default 0.002
        As in :func:`corridor`.
    mismatch : bool, default False
        Demos from smooth detours (marker: clearance 45 mm, half-length 7 cm; cup: 28 mm, 5 cm).
    goal : (float, float), default (0.40, 0.12)
        The training dustpan position.
    goal_shift : (float, float), default (0.03, 0.04)
        Largest move of the test dustpans in x and y.

    Returns
    -------
    Scenario
    """
    _check_common(seed, n_train, n_test, n_samples, noise)
    g = np.asarray(goal, dtype=float).reshape(-1)
    if g.shape != (2,) or not np.all(np.isfinite(g)) or g[0] < 0.2 or abs(g[1]) < 0.03:
        raise ValueError(f"`goal` must be (x >= 0.2, |y| >= 0.03), got {goal!r}")
    gs = np.asarray(goal_shift, dtype=float).reshape(-1)
    if (
        gs.shape != (2,)
        or np.any(~np.isfinite(gs))
        or np.any(gs < 0)
        or gs[0] > 0.5 * g[0]
        or gs[1] > 0.5 * abs(g[1])
    ):
        raise ValueError(
            f"`goal_shift` must be two non-negative values up to half the goal, got {goal_shift!r}"
        )
    T = int(n_samples)
    h = time_profile(T)
    start = np.zeros(2)
    nominal = np.column_stack([g[0] * h, g[1] * h**2])
    reward = Reward(Q=list(SWEEP_Q), R_inv={k: list(v) for k, v in SWEEP_R_INV.items()})
    mpc = MPC(horizon=10, lag=0.5)
    ss = np.random.SeedSequence([int(seed), 2])
    layout_rng = np.random.default_rng(ss)
    goal_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 3]))

    n = n_train + n_test
    nominals = [nominal]
    for i in range(1, n):
        if i < n_train:
            nominals.append(nominal)
        else:
            g_test = g + goal_rng.uniform(-1.0, 1.0, size=2) * gs
            nominals.append(goal_scaled(nominal, g_test))
    ranges = {"marker": (0.012, 0.030), "cup": (0.012, 0.024)}

    def drawer(i: int):
        k = i % len(_SWEEP_PATTERNS) if i < n_train else _SWEEP_TEST_ORDER[(i - n_train) % 4]
        pattern = _SWEEP_PATTERNS[k]

        def draw():
            windows = [(0.38, 0.62)] if len(pattern) == 1 else [(0.34, 0.42), (0.60, 0.68)]
            spec = []
            for (cls, side), (a, b) in zip(pattern, windows):
                idx = int(round(layout_rng.uniform(a, b) * (T - 1)))
                spec.append((cls, idx, side * layout_rng.uniform(*ranges[cls])))
            return spec

        return draw

    slots = [(nominals[i], _left_normals(nominals[i]), drawer(i)) for i in range(n)]
    return _finish(
        "sweep", seed, noise, mismatch, reward, mpc, ["marker", "cup"], slots, n_train,
        None, SWEEP_DETOUR, start, {"goal_shift": tuple(gs.tolist())},
    )  # fmt: skip


def reach3d(
    seed: int = 0,
    *,
    n_train: int = 8,
    n_test: int = 4,
    n_samples: int = 120,
    noise: float = 0.002,
    mismatch: bool = False,
    goal: tuple = (0.30, 0.08, 0.12),
    length_spread: float = 0.25,
) -> Scenario:
    r"""A 3-D reach past a marker: demos of different lengths that detour in the xy plane only.

    Nominal path from the origin to ``goal`` :math:`g`: :math:`x^N(\tau) = (g_x h,\; g_y h^2,\;
    g_z h)` with :math:`h` the :func:`time_profile` (rising steadily in z while bending in xy). MPC:
    lag 0.5, horizon 10, no bounds. Ground truth :math:`Q = \mathrm{diag}(200, 200, 200)`,
    :math:`R^{-1}_{marker} = \mathrm{diag}(500, 700, 600)`. One ``marker`` per demo at the height
    of the path, anchored between 38% and 62% of the samples and offset by 8 to 25 mm along the
    path's *horizontal* normal (the xy tangent turned by 90 degrees), sides alternating: the
    detours are in the xy plane, nothing in the demos shows how hard the actor holds its height
    (:math:`Q_z` and :math:`R^{-1}_z` are barely determined; the IOC's prior keeps them near their
    start, see docs/emulate.md).

    Every demo is planned at T = ``n_samples`` and then resampled (linear interpolation in
    normalised time) to its own length, drawn uniformly in ``[(1 - s) T, (1 + s) T]`` with
    :math:`s` = ``length_spread``, before the noise is added; ``train_paths`` and ``test_paths``
    are the clean paths at the same lengths. The test environments keep the start and goal.

    Parameters
    ----------
    seed : int, default 0
    n_train, n_test : int, default 8 and 4
    n_samples : int, default 120
        T of the planned paths (100 to 400); ``nominal`` has this length.
    noise : float, default 0.002
        As in :func:`corridor`.
    mismatch : bool, default False
        Demos from a smooth detour (clearance 40 mm, half-length 7 cm) instead of the model.
    goal : (float, float, float), default (0.30, 0.08, 0.12)
        The goal, metres (x >= 0.2, |y| >= 0.03, |z| <= 0.3).
    length_spread : float, default 0.25
        Relative spread of the demo lengths (0 to 0.5; 0 gives every demo T samples).

    Returns
    -------
    Scenario
    """
    _check_common(seed, n_train, n_test, n_samples, noise)
    g = np.asarray(goal, dtype=float).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or g[0] < 0.2 or abs(g[1]) < 0.03 or abs(g[2]) > 0.3:
        raise ValueError(f"`goal` must be (x >= 0.2, |y| >= 0.03, |z| <= 0.3), got {goal!r}")
    if not np.isfinite(length_spread) or not 0.0 <= float(length_spread) <= 0.5:
        raise ValueError(f"`length_spread` must be in [0, 0.5], got {length_spread!r}")
    T = int(n_samples)
    h = time_profile(T)
    nominal = np.column_stack([g[0] * h, g[1] * h**2, g[2] * h])
    normals = _xy_normals(nominal)
    reward = Reward(Q=list(REACH3D_Q), R_inv={k: list(v) for k, v in REACH3D_R_INV.items()})
    mpc = MPC(horizon=10, lag=0.5)
    layout_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 4]))
    length_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 5]))

    def drawer(i: int):
        side = 1.0 if i % 2 == 0 else -1.0

        def draw():
            idx = int(round(layout_rng.uniform(0.38, 0.62) * (T - 1)))
            return [("marker", idx, side * layout_rng.uniform(0.008, 0.025))]

        return draw

    n = n_train + n_test
    lo, hi = (1.0 - float(length_spread)) * T, (1.0 + float(length_spread)) * T
    lengths = [max(3, int(round(length_rng.uniform(lo, hi)))) for _ in range(n)]
    slots = [(nominal, normals, drawer(i)) for i in range(n)]
    return _finish(
        "reach3d", seed, noise, mismatch, reward, mpc, ["marker"], slots, n_train,
        None, REACH3D_DETOUR, nominal[0], {"goal": tuple(g.tolist())}, lengths,
    )  # fmt: skip


@dataclass(frozen=True)
class MovingScenario:
    """The corridor with markers that move (issue 12): static demos to learn from, moving ones to test.

    Attributes
    ----------
    name : str
        ``"conveyor"``.
    train : tuple of lfd.Demo
        Static demos (the :func:`corridor`'s training demos, the paper's kind of data).
    test : tuple of lfd.Demo
        Moving demos: the true model replanning online (:class:`lfd.OnlinePlanner`, the true
        reward, the markers' positions and velocities at every tick) plus the corridor's noise;
        their ``obstacles`` are the markers at t = 0.
    test_paths : tuple of numpy.ndarray (T, p)
        The noise-free moving demos.
    markers : tuple of (positions (n, p), velocities (n, p))
        Each test demo's markers at t = 0 and their constant velocities (m/s).
    nominal : numpy.ndarray (T, p)
        The true nominal path.
    reward : lfd.Reward
        The true reward.
    mpc : lfd.MPC
        The MPC settings (the corridor's walls).
    dt : float
        Seconds between samples (the motion takes ``(T - 1) dt``).
    """

    name: str
    train: tuple
    test: tuple
    test_paths: tuple
    markers: tuple
    nominal: np.ndarray
    reward: object
    mpc: object
    dt: float

    def positions(self, k: int, i: int) -> np.ndarray:
        """Test demo ``k``'s markers at sample ``i`` (n, p)."""
        p0, v = self.markers[k]
        return p0 + v * (i * self.dt)


def online_path(nominal, reward, mpc, markers, dt) -> np.ndarray:
    """The path of :class:`lfd.OnlinePlanner` around markers ``(p0 (n, p), v (n, p))`` moving at
    constant velocity, given their positions and velocities at every tick; shape (T, p)."""
    from ..online import OnlinePlanner

    p0, v = markers
    op = OnlinePlanner(nominal, reward, mpc, max_obstacles=len(p0), dt=dt)
    path = [op.position]
    while not op.done:
        path.append(op.step(np.ascontiguousarray(p0 + v * (op.sample * dt)), v))
    return np.array(path)


def conveyor(seed: int = 0, *, n_train: int = 8, n_test: int = 4, noise: float = 0.002,
             duration: float = 2.4) -> MovingScenario:  # fmt: skip
    r"""The corridor (:func:`corridor`) with markers that move, for the online planner.

    Training demos are the corridor's static ones (the reward is learnt from static demos only,
    as the paper's data would be). In each test demo (the motion takes ``duration`` seconds) a
    marker rides a conveyor across the path: it crosses the nominal, upwards or downwards
    (alternating), at 4 to 8 cm/s, at a uniform 40 % to 60 % of the path when the actor is there,
    1 mm off the crossing point so the side is defined; a second marker moves along the path
    at 3 to 6 cm/s, 25 to 35 mm to one side, starting near the path's start. The demos are the
    true model replanning online around them (:func:`online_path`) plus the corridor's noise.

    Parameters
    ----------
    seed : int, default 0
    n_train, n_test : int, default 8 and 4
    noise : float, default 0.002
    duration : float, default 2.4
        Seconds the motion takes.

    Returns
    -------
    MovingScenario
    """
    base = corridor(seed, n_train=n_train, n_test=1, noise=noise)
    nominal, reward, mpc = base.nominal, base.reward, base.mpc
    T = nominal.shape[0]
    dt = float(duration) / (T - 1)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 11]))
    noise_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 12]))
    normals = _left_normals(nominal)
    tests, cleans, markers = [], [], []
    for k in range(int(n_test)):
        i_cross = int(round(rng.uniform(0.4, 0.6) * (T - 1)))
        up = 1.0 if k % 2 == 0 else -1.0
        speed = rng.uniform(0.04, 0.08)
        v0 = up * speed * normals[i_cross]
        cross = nominal[i_cross] + 0.001 * up * normals[i_cross]
        p0 = cross - v0 * (i_cross * dt)
        side = 1.0 if k % 2 == 0 else -1.0
        v1 = np.array([rng.uniform(0.03, 0.06), 0.0])
        p1 = nominal[5] + side * rng.uniform(0.025, 0.035) * normals[5]
        mk = (np.array([p0, p1]), np.array([v0, v1]))
        clean = online_path(nominal, reward, mpc, mk, dt)
        pts, _, _ = _noisy(noise_rng, clean, float(noise), T)
        tests.append(Demo(pts, [Obstacle(p0, "marker"), Obstacle(p1, "marker")]))
        clean.setflags(write=False)
        cleans.append(clean)
        markers.append(mk)
    return MovingScenario(
        name="conveyor", train=base.train, test=tuple(tests), test_paths=tuple(cleans),
        markers=tuple(markers), nominal=nominal, reward=reward, mpc=mpc, dt=dt,
    )  # fmt: skip
