"""A straightforward numpy/scipy implementation of lfd's emulate-tier forward problem.

This is the baseline that ``lfd.plan`` is checked against (``tests/test_baseline_parity.py``) and
timed against (``benches/compare_mpc.py``). It follows ``docs/emulate-spec.md`` literally:

- frame: unit tangents by central differences (one-sided at the ends); in 2-D the left normal, in
  3-D a rotation-minimising frame by double reflection (Wang et al. 2008);
- offsets ``d_{t+1} = A d_t + B u_t`` (default lag ``A = a I``, ``B = (1 - a) I``), position
  ``x_t = xN_t + N_t d_t``;
- the reward ``R(x) = -(x - xN)^T Q (x - xN) - sum_j exp(-(x - O_j)^T Rinv_c(j) (x - O_j))``;
- the terminal weights ``w_s = 1e6 / l^2 * 10^(-12 tau_s / 0.2)``, ``tau_s = (T - 1 - s) / (T - 1)``,
  over the last 20% of the samples (zero before; ``l`` the nominal's largest coordinate range);
- at each step t the horizon ``H_t = min(Tp, T - 1 - t)`` and
  ``J(U) = sum_k (-R(x_{t+k}) + w_{t+k} |d_{t+k}|^2)``,
  minimised by scipy's L-BFGS-B in the box ``[max(-u_max, d_min), min(u_max, d_max)]`` (lag form)
  or ``[-u_max, u_max]`` (user A, B), warm-started from the previous solution shifted by one and
  clipped into the box; a step is converged when the projected gradient's infinity norm is below
  ``tol``; at a stationary point with negative curvature (a saddle, e.g. an obstacle exactly on a
  straight path) a step along the most negative curvature direction (signed to descend, ties towards
  positive offsets), then L-BFGS-B again.

The offsets over the horizon are the linear map ``D = P d_t + M U``; the cost's gradient
``M^T dJ/dD`` and Hessian ``M^T (d^2 J/dD^2) M`` are analytic; everything else is
plain numpy. No lfd code is used here, so that the comparison is independent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import minimize

#: At most this many negative-curvature escapes per step (as lfd).
_MAX_ESCAPES = 4

__all__ = ["Settings", "TrueReward", "frame", "settings_from", "reward_from", "plan", "mpc_step"]


@dataclass
class TrueReward:
    """The reward's diagonals: ``Q`` (p,) and ``R_inv`` {class: (p,)}."""

    Q: np.ndarray
    R_inv: dict


@dataclass
class Settings:
    """MPC settings of the spec (defaults as in ``lfd.MPC``)."""

    horizon: int = 10
    lag: float = 0.5
    u_max: Optional[float] = None
    d_bounds: Optional[tuple] = None
    A: Optional[np.ndarray] = None
    B: Optional[np.ndarray] = None
    max_iter: int = 100
    tol: float = 1e-8


def _diag(v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return np.diag(a).copy() if a.ndim == 2 else a.reshape(-1).copy()


def reward_from(reward) -> TrueReward:
    """Read ``Q`` and ``R_inv`` (diagonals or diagonal matrices) from any reward-like object."""
    return TrueReward(Q=_diag(reward.Q), R_inv={str(c): _diag(v) for c, v in dict(reward.R_inv).items()})


def settings_from(mpc) -> Settings:
    """Read the spec's MPC settings from any object with those attribute names (or None)."""
    if mpc is None:
        return Settings()
    s = Settings()
    for name in ("horizon", "lag", "u_max", "d_bounds", "A", "B", "max_iter", "tol"):
        if hasattr(mpc, name):
            setattr(s, name, getattr(mpc, name))
    return s


def frame(nominal: np.ndarray) -> np.ndarray:
    """Normal bases ``N_t`` of the spec, shape (T, p, m)."""
    xn = np.asarray(nominal, dtype=float)
    T, p = xn.shape
    tau = np.empty_like(xn)
    tau[1:-1] = xn[2:] - xn[:-2]
    tau[0] = xn[1] - xn[0]
    tau[-1] = xn[-1] - xn[-2]
    norms = np.linalg.norm(tau, axis=1)
    extent = np.max(np.ptp(xn, axis=0))
    if np.any(norms < 1e-12 * (1.0 + extent)):
        raise ValueError("`nominal` has repeated points (undefined tangent)")
    tau /= norms[:, None]
    if p == 2:
        return np.stack([-tau[:, 1], tau[:, 0]], axis=1)[:, :, None]
    n = np.empty_like(xn)
    e = np.zeros(3)
    e[int(np.argmin(np.abs(tau[0])))] = 1.0
    r = e - (e @ tau[0]) * tau[0]
    n[0] = r / np.linalg.norm(r)
    for i in range(T - 1):
        v1 = xn[i + 1] - xn[i]
        c1 = v1 @ v1
        r_l = n[i] - (2.0 / c1) * (v1 @ n[i]) * v1
        t_l = tau[i] - (2.0 / c1) * (v1 @ tau[i]) * v1
        v2 = tau[i + 1] - t_l
        c2 = v2 @ v2
        r_next = r_l - (2.0 / c2) * (v2 @ r_l) * v2 if c2 > 0.0 else r_l
        r_next = r_next - (r_next @ tau[i + 1]) * tau[i + 1]
        n[i + 1] = r_next / np.linalg.norm(r_next)
    b = np.cross(tau, n)
    return np.stack([n, b], axis=2)


class _Problem:
    """Precomputed data of one plan: frame, dynamics, box and the obstacles' parameters."""

    def __init__(self, nominal, obstacles, reward, mpc):
        self.xn = np.ascontiguousarray(nominal, dtype=float)
        self.T, self.p = self.xn.shape
        self.m = self.p - 1
        self.N = frame(self.xn)
        rw = reward_from(reward)
        st = settings_from(mpc)
        self.q = np.asarray(rw.Q, dtype=float)
        obs = list(obstacles)
        self.O = np.array([np.asarray(o.position, dtype=float) for o in obs]).reshape(len(obs), self.p)
        self.Ri = np.array([rw.R_inv[o.cls] for o in obs], dtype=float).reshape(len(obs), self.p)
        self.horizon = int(st.horizon)
        self.max_iter = int(st.max_iter)
        self.tol = float(st.tol)
        m = self.m
        inf = np.inf
        u_max = inf if st.u_max is None else float(st.u_max)
        lo = np.full(m, -u_max)
        hi = np.full(m, u_max)
        if st.A is None and st.B is None:
            a = float(st.lag)
            self.A = a * np.eye(m)
            self.B = (1.0 - a) * np.eye(m)
            if st.d_bounds is not None:
                d_min, d_max = st.d_bounds
                lo = np.maximum(lo, np.broadcast_to(np.asarray(d_min, dtype=float), (m,)))
                hi = np.minimum(hi, np.broadcast_to(np.asarray(d_max, dtype=float), (m,)))
        else:
            self.A = np.asarray(st.A, dtype=float).reshape(m, m)
            self.B = np.asarray(st.B, dtype=float).reshape(m, m)
            if st.d_bounds is not None:
                raise ValueError("`d_bounds` cannot be combined with a user A, B")
        self.lo, self.hi = lo, hi
        tau = (self.T - 1 - np.arange(self.T)) / (self.T - 1)
        w_end = 1e6 / np.max(np.ptp(self.xn, axis=0)) ** 2
        self.w = np.where(tau <= 0.2, w_end * 10.0 ** (-12.0 * tau / 0.2), 0.0)
        self._cache: dict = {}

    def _maps(self, H: int):
        """``D = P d_t + M U`` over a horizon of H steps (stacked offsets and commands)."""
        if H not in self._cache:
            m = self.m
            P = np.zeros((H * m, m))
            M = np.zeros((H * m, H * m))
            Ak = np.eye(m)
            powers = [np.eye(m)]
            for _ in range(H):
                powers.append(self.A @ powers[-1])
            for k in range(H):
                Ak = powers[k + 1]
                P[k * m : (k + 1) * m] = Ak
                for j in range(k + 1):
                    M[k * m : (k + 1) * m, j * m : (j + 1) * m] = powers[k - j] @ self.B
            self._cache[H] = (P, M)
        return self._cache[H]

    def cost_grad(self, uflat: np.ndarray, t: int, d_t: np.ndarray):
        """``J(U)`` and its gradient for the step at t with current offset ``d_t``."""
        m = self.m
        H = uflat.size // m
        P, M = self._maps(H)
        D = (P @ d_t + M @ uflat).reshape(H, m)
        Nk = self.N[t + 1 : t + 1 + H]  # (H, p, m)
        dx = np.einsum("kpm,km->kp", Nk, D)  # x - xN
        x = self.xn[t + 1 : t + 1 + H] + dx
        J = float(np.sum(self.q * dx * dx))
        gx = 2.0 * self.q * dx
        if self.O.shape[0]:
            r = x[:, None, :] - self.O[None, :, :]  # (H, J, p)
            e = np.exp(-np.sum(self.Ri * r * r, axis=2))  # (H, J)
            J += float(np.sum(e))
            gx -= 2.0 * np.einsum("kj,jp,kjp->kp", e, self.Ri, r)
        w = self.w[t + 1 : t + 1 + H]
        J += float(np.sum(w[:, None] * D * D))
        gd = (np.einsum("kpm,kp->km", Nk, gx) + 2.0 * w[:, None] * D).reshape(-1)
        return J, M.T @ gd

    def hessian(self, uflat: np.ndarray, t: int, d_t: np.ndarray) -> np.ndarray:
        """The exact Hessian of ``J`` in U: ``M^T blockdiag(N_k^T (d^2 c / dx^2) N_k) M``."""
        m = self.m
        H = uflat.size // m
        P, M = self._maps(H)
        D = (P @ d_t + M @ uflat).reshape(H, m)
        Nk = self.N[t + 1 : t + 1 + H]
        x = self.xn[t + 1 : t + 1 + H] + np.einsum("kpm,km->kp", Nk, D)
        hx = np.zeros((H, self.p, self.p))
        hx[:, range(self.p), range(self.p)] = 2.0 * self.q
        if self.O.shape[0]:
            r = x[:, None, :] - self.O[None, :, :]
            e = np.exp(-np.sum(self.Ri * r * r, axis=2))
            w = self.Ri[None, :, :] * r  # Rinv r, (H, J, p)
            hx += np.einsum("kj,kjp,kjq->kpq", 4.0 * e, w, w)
            hx[:, range(self.p), range(self.p)] -= 2.0 * np.einsum("kj,jp->kp", e, self.Ri)
        hd = np.einsum("kpm,kpq,kqn->kmn", Nk, hx, Nk)
        hd += 2.0 * self.w[t + 1 : t + 1 + H, None, None] * np.eye(m)
        Hd = np.zeros((H * m, H * m))
        for k in range(H):
            Hd[k * m : (k + 1) * m, k * m : (k + 1) * m] = hd[k]
        return M.T @ Hd @ M

    def escape(self, u: np.ndarray, t: int, d_t: np.ndarray) -> Optional[np.ndarray]:
        """At a stationary point: a step along the most negative curvature of the free variables.

        The spec's rule: sign to descend, ties broken towards positive offsets; Armijo backtracking.
        Returns the new point, or None at a local minimum.
        """
        H = u.size // self.m
        lo = np.tile(self.lo, H)
        hi = np.tile(self.hi, H)
        f, g = self.cost_grad(u, t, d_t)
        at_lo = (u - lo <= 1e-12 * (1.0 + np.abs(lo))) & (g > 0)
        at_hi = (hi - u <= 1e-12 * (1.0 + np.abs(hi))) & (g < 0)
        free = np.flatnonzero(~(at_lo | at_hi))
        if free.size == 0:
            return None
        w, V = np.linalg.eigh(self.hessian(u, t, d_t)[np.ix_(free, free)])
        lmin = w[0]
        if not lmin < -1e-10 * np.max(np.abs(w)):
            return None
        v = V[:, 0]
        gv = float(g[free] @ v)
        flip = gv > 0 if abs(gv) > 1e-12 * (1.0 + np.max(np.abs(g[free]))) else v.sum() < 0
        if flip:
            v = -v
        alpha = 2.0 / np.sqrt(-lmin)
        for _ in range(40):
            trial = u.copy()
            trial[free] = np.clip(u[free] + alpha * v, lo[free], hi[free])
            moved = float(np.sum((trial - u) ** 2))
            if self.cost_grad(trial, t, d_t)[0] < f - 1e-4 * (-lmin) * moved:
                return trial
            alpha *= 0.5
        return None

    def box(self, H: int):
        return list(zip(np.tile(self.lo, H), np.tile(self.hi, H)))

    def projected_grad_norm(self, uflat, g, H):
        lo = np.tile(self.lo, H)
        hi = np.tile(self.hi, H)
        pg = np.clip(uflat - g, lo, hi) - uflat
        return float(np.max(np.abs(pg))) if pg.size else 0.0

    def solve_step(self, t: int, d_t: np.ndarray, U0: np.ndarray):
        H = U0.shape[0]
        lo = np.tile(self.lo, H)
        hi = np.tile(self.hi, H)
        u = np.clip(U0.reshape(-1), lo, hi)
        nit = nfev = 0
        for _ in range(1 + _MAX_ESCAPES):
            res = minimize(
                self.cost_grad,
                u,
                args=(t, d_t),
                jac=True,
                method="L-BFGS-B",
                bounds=self.box(H),
                options={"maxiter": self.max_iter, "gtol": self.tol, "ftol": 0.0, "maxcor": 10},
            )
            u, nit, nfev = res.x, nit + int(res.nit), nfev + int(res.nfev)
            moved = self.escape(u, t, d_t)
            if moved is None:
                break
            u = moved
        _, g = self.cost_grad(u, t, d_t)
        pg = self.projected_grad_norm(u, g, H)
        return u.reshape(H, self.m), nit, pg < self.tol, nfev


def plan(nominal, obstacles, reward, mpc=None) -> dict:
    """The closed-loop MPC path of the spec.

    Returns a dict with ``path`` (T, p), ``offsets`` (T, m), ``commands`` (T-1, m), ``iterations``
    (T-1,), ``converged`` (T-1,) and ``nfev`` (total cost evaluations).
    """
    pb = _Problem(nominal, obstacles, reward, mpc)
    T, m = pb.T, pb.m
    offsets = np.zeros((T, m))
    commands = np.zeros((T - 1, m))
    iters = np.zeros(T - 1, dtype=int)
    conv = np.zeros(T - 1, dtype=bool)
    nfev = 0
    U = None
    for t in range(T - 1):
        H = min(pb.horizon, T - 1 - t)
        if U is None:
            U0 = np.zeros((H, m))
        else:
            U0 = np.vstack([U[1:], U[-1:]])[:H]
        U, it, ok, nf = pb.solve_step(t, offsets[t], U0)
        iters[t], conv[t] = it, ok
        nfev += nf
        commands[t] = U[0]
        offsets[t + 1] = pb.A @ offsets[t] + pb.B @ U[0]
    path = pb.xn + np.einsum("tpm,tm->tp", pb.N, offsets)
    return {
        "path": path,
        "offsets": offsets,
        "commands": commands,
        "iterations": iters,
        "converged": conv,
        "nfev": nfev,
    }


def mpc_step(nominal, obstacles, reward, mpc=None, t: int = 0, d_t=None, U0=None):
    """One MPC step at time t from offset ``d_t`` and warm start ``U0`` (default zeros).

    Returns ``(U, iterations, converged)``.
    """
    pb = _Problem(nominal, obstacles, reward, mpc)
    H = min(pb.horizon, pb.T - 1 - t)
    d_t = np.zeros(pb.m) if d_t is None else np.asarray(d_t, dtype=float)
    U0 = np.zeros((H, pb.m)) if U0 is None else np.asarray(U0, dtype=float).reshape(H, pb.m)
    U, it, ok, _ = pb.solve_step(t, d_t, U0)
    return U, it, ok
