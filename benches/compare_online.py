"""Section ``online`` of ``benches/compare.py``: one control tick of lfd.OnlinePlanner against a
numpy/scipy tick and movement_primitives' DMP step with its obstacle coupling term.

The task: the corridor's nominal path (T = 201, walls of +-20 mm, horizon 10, dt = 10 ms) with 0,
2 and 10 markers that move (every third along the path at 2 cm/s, the others across it at 1 cm/s,
on alternating sides, 8 to 15 mm off the path at the start, 20 to 27 mm with 10 markers so that
the actor weaves between them instead of resting on a wall). Each tick gets the markers' positions
and velocities now.

- lfd: ``OnlinePlanner.step`` (one call into the core: constant-velocity prediction over the
  horizon, one projected-Newton MPC step, warm-started from the previous tick).
- numpy/scipy: the same tick with ``benches/baseline_mpc.py``'s step problem (scipy's L-BFGS-B
  over the horizon, the same cost with the obstacles predicted at constant velocity, warm start
  shifted by one). Before timing it is checked to follow the same path as lfd (max gap printed).
- movement_primitives: ``DMP.step`` (rk4-cython) of a DMP fitted to the nominal, with one
  ``CouplingTermObstacleAvoidance2D`` per marker (Hoffmann et al. 2009, its default gains),
  moved to the marker's position every tick (one integration step per tick, ``int_dt = dt``,
  and its compiled acceleration where available: the peer's fastest settings). It reacts to the
  markers but has no learnt clearance; it is timed as the cost of a reactive step.

Every tick is timed on its own (``time.perf_counter``); the rows give the median, the notes the
p99. ``--quick`` runs fewer ticks.
"""

from __future__ import annotations

import time

import numpy as np

import baseline_mpc
import lfd
from lfd.paper import scenarios

T = 201
DT = 0.01


def _task():
    h = scenarios.time_profile(T)
    nominal = np.column_stack([0.26 * h, 0.006 * np.sin(np.pi * h)])
    reward = lfd.Reward(
        Q=list(scenarios.CORRIDOR_Q), R_inv={k: list(v) for k, v in scenarios.CORRIDOR_R_INV.items()}
    )
    mpc = lfd.MPC(horizon=10, lag=0.5, d_bounds=(-0.02, 0.02))
    return nominal, reward, mpc


def movers(nominal: np.ndarray, n: int):
    """``(positions(t) -> (n, 2), velocities (n, 2))`` of the moving markers."""
    if n == 0:
        return (lambda t: np.empty((0, 2))), np.empty((0, 2))
    idx = np.linspace(40, 160, n).round().astype(int)
    normals = scenarios._left_normals(nominal)
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    # ten markers 8 mm off would pin the actor to a wall; from 20 mm they make it weave
    off = side * ((0.008 if n <= 2 else 0.02) + 0.0035 * (np.arange(n) % 3))
    p0 = nominal[idx] + off[:, None] * normals[idx]
    vel = np.where((np.arange(n) % 3 == 0)[:, None], [0.02, 0.0], 0.0) + np.where(
        (np.arange(n) % 3 != 0)[:, None], -side[:, None] * np.array([0.0, 0.01]), 0.0
    )
    vel = np.ascontiguousarray(vel)
    return (lambda t: np.ascontiguousarray(p0 + vel * t)), vel


class ScipyTick(baseline_mpc._Problem):
    """The numpy/scipy tick: baseline_mpc's step problem with predicted obstacles per stage."""

    def __init__(self, nominal, reward, mpc, dt):
        super().__init__(nominal, [], reward, mpc)
        self.ri = np.asarray(baseline_mpc.reward_from(reward).R_inv["marker"], dtype=float)
        self.dt = dt
        self.reset()

    def reset(self):
        self.t = 0
        self.d = np.zeros(self.m)
        self.U = None

    def _pred(self, H):
        k = np.arange(1, H + 1)[:, None, None]
        return self.O0[None, :, :] + k * self.dt * self.V[None, :, :]  # (H, J, p)

    def cost_grad(self, uflat, t, d_t):
        m = self.m
        H = uflat.size // m
        P, M = self._maps(H)
        D = (P @ d_t + M @ uflat).reshape(H, m)
        Nk = self.N[t + 1 : t + 1 + H]
        dx = np.einsum("kpm,km->kp", Nk, D)
        x = self.xn[t + 1 : t + 1 + H] + dx
        J = float(np.sum(self.q * dx * dx))
        gx = 2.0 * self.q * dx
        if self.O0.shape[0]:
            r = x[:, None, :] - self._pred(H)
            e = np.exp(-np.sum(self.ri * r * r, axis=2))
            J += float(np.sum(e))
            gx -= 2.0 * np.einsum("kj,p,kjp->kp", e, self.ri, r)
        gd = np.einsum("kpm,kp->km", Nk, gx).reshape(-1)
        return J, M.T @ gd

    def escape(self, u, t, d_t):
        return None  # no saddles in this task (no marker exactly on the path)

    def step(self, positions, velocities):
        self.O0, self.V = positions, velocities
        t, m = self.t, self.m
        H = min(self.horizon, self.T - 1 - t)
        U0 = np.zeros((H, m)) if self.U is None else np.vstack([self.U[1:], self.U[-1:]])[:H]
        self.U, _, _, _ = self.solve_step(t, self.d, U0)
        self.d = self.A @ self.d + self.B @ self.U[0]
        self.t += 1
        return self.xn[self.t] + self.N[self.t] @ self.d


def _mp_dmp(nominal):
    from movement_primitives.dmp import DMP

    dmp = DMP(n_dims=2, execution_time=(T - 1) * DT, dt=DT, n_weights_per_dim=50, int_dt=DT)
    dmp.imitate(np.arange(T) * DT, nominal)
    dmp.configure(start_y=nominal[0], goal_y=nominal[-1])
    return dmp


class _Coupled:
    """The sum of one movement_primitives obstacle coupling term per marker."""

    def __init__(self, n):
        from movement_primitives.dmp import CouplingTermObstacleAvoidance2D

        self.terms = [CouplingTermObstacleAvoidance2D(np.zeros(2), fast=True) for _ in range(n)]

    def move(self, positions):
        for term, p in zip(self.terms, positions):
            term.obstacle_position = p

    def coupling(self, y, yd):
        cd = np.zeros_like(y)
        cdd = np.zeros_like(y)
        for term in self.terms:
            a, b = term.coupling(y, yd)
            cd += a
            cdd += b
        return cd, cdd


def _percentiles(times):
    t = np.sort(np.asarray(times))
    return float(np.median(t)), float(t[int(round(0.99 * (len(t) - 1)))])


def _time_ticks(make, tick, n_ticks):
    """Per-tick times of ``tick(state, i)`` over ``n_ticks`` ticks (a new run every T - 1)."""
    times = []
    state = make()
    i = 0
    for _ in range(n_ticks):
        if i == T - 1:
            state, i = make(), 0
        t0 = time.perf_counter()
        tick(state, i)
        times.append(time.perf_counter() - t0)
        i += 1
    return times


def _case(nominal, reward, mpc, n: int, quick: bool) -> list:
    at, vel = movers(nominal, n)
    pos = [at(i * DT) for i in range(T)]
    # the same path first
    op = lfd.OnlinePlanner(nominal, reward, mpc, max_obstacles=max(n, 1), dt=DT)
    base = ScipyTick(nominal, reward, mpc, DT)
    gap = 0.0
    for i in range(T - 1):
        gap = max(gap, float(np.linalg.norm(op.step(pos[i], vel) - base.step(pos[i], vel))))
    if gap > 1e-6:
        raise AssertionError(f"lfd and the scipy tick differ by {gap:.3g} m with {n} markers")
    dmp = _mp_dmp(nominal)
    coupled = _Coupled(n) if n else None

    def planner_tick(state, i):
        state.step(pos[i], vel)

    def mp_tick(state, i):
        if coupled is not None:
            coupled.move(pos[i])
        state[0], state[1] = dmp.step(state[0], state[1], coupling_term=coupled)

    def fresh(obj):
        obj.reset()
        return obj

    n_lfd, n_peer = (4000, 400) if quick else (40000, 2000)
    t_lfd = _percentiles(_time_ticks(lambda: fresh(op), planner_tick, n_lfd))
    t_sp = _percentiles(_time_ticks(lambda: fresh(base), planner_tick, n_peer))
    t_mp = _percentiles(_time_ticks(lambda: [nominal[0].copy(), np.zeros(2)], mp_tick, n_peer))
    case = f"{n} moving markers"
    lfd_p99 = f"lfd p99 {t_lfd[1] * 1e6:.1f} us"
    return [
        dict(task="online tick", case=case, lfd_s=t_lfd[0], peer="scipy L-BFGS-B tick", peer_s=t_sp[0],
             note=f"{lfd_p99}, scipy p99 {t_sp[1] * 1e6:.0f} us; same path: max gap {gap:.1e} m"),
        dict(task="online tick", case=case, lfd_s=t_lfd[0], peer="mp DMP coupled step", peer_s=t_mp[0],
             note=f"{lfd_p99}, mp p99 {t_mp[1] * 1e6:.1f} us"),
    ]  # fmt: skip


def run(quick: bool) -> list:
    nominal, reward, mpc = _task()
    rows = []
    for n in (0, 2, 10):
        rows.extend(_case(nominal, reward, mpc, n, quick))
    return rows
