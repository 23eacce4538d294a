r"""Inverse optimal control: learn the reward of the emulate tier from demonstrations (eq. 6).

.. math::

    \theta^* = \arg\min_\theta L(\theta), \qquad
    L(\theta) = \sum_d \sum_i \lVert \bar x_{\theta, E_d}(i) - x_d(i) \rVert^2,

with :math:`\bar x_{\theta,E_d}` the closed-loop MPC path (:func:`lfd.plan`) in demo d's
environment around the nominal path, and :math:`\theta = \log([\mathrm{diag}\,Q,
\mathrm{diag}\,R^{-1}_{c_1}, \dots])`. The gradient is exact: implicit differentiation of every
MPC step's optimality conditions (active bounds held fixed), carried forward through the offset
dynamics. The optimiser is argmin's L-BFGS from one or more seeded starts; the forward solves of
all demos run in parallel in Rust with the GIL released.

Reference: Ghalamzan, Paxton, Hager, Bascetta, ICRA 2015, section III-B.
"""

from __future__ import annotations

import numpy as np

from . import _check, _core
from .demo import _demo_list
from .errors import NotFittedError
from .mpc import MPC, Reward, _mpc, _paths

__all__ = ["IOC", "IOCReport"]


class IOCReport:
    """What :meth:`IOC.fit` did, and how well the data determine each parameter.

    Attributes
    ----------
    components : tuple of str
        Names of the entries of theta: ``Q[0]``, ``Q[1]``, ..., ``R_inv["marker"][0]``, ...
    iterations : list of lfd._core.IocIteration
        Every L-BFGS iteration of every start, with the attributes ``start``, ``iteration``,
        ``loss``, ``grad_norm``, ``n_forward`` (forward solves so far), ``elapsed`` (s), ``theta``.
    loss_history : ndarray
        The losses of ``iterations``.
    starts : list of lfd._core.IocStart
        Per start, the attributes ``init``, ``theta``, ``loss``, ``iterations``, ``n_forward``,
        ``termination``, ``status``, ``restarts``, ``wall_time``.
    best_start : int
    theta : ndarray
        The fitted log-parameters.
    loss, grad_norm : float
        :math:`L` and :math:`\\lVert \\nabla L \\rVert` at ``theta``.
    n_forward : int
        Forward solves (MPC plans of one demo) in total.
    termination : str
        Why the winning start stopped (text).
    status : str
        The same as a status: ``"converged"``, ``"max_iterations"``, ``"callback"``,
        ``"zero_gradient"``, ``"line_search_failed"`` (no further progress along the search
        direction, also after restarts from the best point with shorter steps; usually a flat
        minimum) or ``"trial_point_failed"`` (a trial point could not be evaluated, also after
        restarts; the result may not be a minimum: :attr:`failed` is True).
    failed : bool
        Whether the fit ended without a usable optimum (``status == "trial_point_failed"``).
    prior_weight, prior_lambda : float
        The log-space prior's weight ``w`` and its curvature scale
        :math:`\\lambda = w\\,\\ell^2` (:math:`\\ell` the nominal path's largest coordinate range).
    prior_center : ndarray, shape (P,)
        The prior's centre (the initial log-parameters).
    prior_loss : float
        :math:`\\lambda \\lVert \\theta - \\theta_0 \\rVert^2` at the solution (``loss`` is the data
        term alone; ``loss_history`` holds the objective, data plus prior).
    prior_share : ndarray, shape (P,)
        The prior's share of the curvature along each component,
        :math:`\\lambda / (\\lambda + s_k^2)` with :math:`s_k` the ``sensitivity``.
    prior_dominated : ndarray of bool, shape (P,)
        ``prior_share > 0.5``: the demos do not determine this component, the prior keeps it near
        its start (e.g. ``Q[2]`` when the demos detour only in xy).
    wall_time : float
        Seconds for the whole fit.
    rms_residual : float
        Root-mean-square residual per coordinate at the solution (units of the demos).
    gn_eigenvalues : ndarray, shape (P,)
        Eigenvalues of the Gauss-Newton matrix :math:`J^\\top J` at the solution, descending
        (:math:`J` the Jacobian of all residuals with respect to theta).
    gn_eigenvectors : ndarray, shape (P, P)
        Matching eigenvectors (columns).
    sensitivity : ndarray, shape (P,)
        Profile sensitivity :math:`s_k = 1/\\sqrt{(J^\\top J)^{-1}_{kk}}`: how much the paths move
        (root of the summed squared change) per unit change of :math:`\\theta_k` once the other
        components re-adjust.
    relative_sensitivity : ndarray, shape (P,)
        :math:`s_k / \\sqrt{\\lambda_{\\max}}`.
    std_error : ndarray, shape (P,)
        Approximate standard error of each log-parameter,
        ``rms_residual * sqrt((J^T J)^-1_kk)`` (meaningful for noisy demos).
    well_determined : ndarray of bool, shape (P,)
        ``relative_sensitivity >= identifiability_threshold``; the other components are barely
        constrained by these demos (e.g. ``Q[0]`` on a path running along x) and should not be
        trusted.
    """

    _FIELDS = (
        "best_start", "theta", "loss", "grad_norm", "n_forward", "termination", "status",
        "prior_weight", "prior_lambda", "prior_center", "prior_loss", "prior_share",
        "prior_dominated", "wall_time", "rms_residual", "gn_eigenvalues", "gn_eigenvectors",
        "sensitivity", "relative_sensitivity", "std_error", "well_determined",
    )  # fmt: skip

    def __init__(self, core: _core.IocReport):
        self.components = tuple(core.components)
        self.iterations = list(core.iterations)
        self.loss_history = core.loss_history
        self.starts = list(core.starts)
        self.failed = core.failed  # no usable optimum (status "trial_point_failed"), the core's rule
        for key in self._FIELDS:
            setattr(self, key, getattr(core, key))

    _ITERATION = ("start", "iteration", "loss", "grad_norm", "n_forward", "elapsed", "theta")
    _START = ("init", "theta", "loss", "iterations", "n_forward", "termination", "status", "restarts",
              "wall_time")  # fmt: skip

    def to_dict(self) -> dict:
        """All fields as a plain dict (arrays as lists, iterations and starts as dicts)."""

        def plain(v):
            return v.tolist() if isinstance(v, np.ndarray) else v

        out = {k: plain(getattr(self, k)) for k in self._FIELDS}
        out["components"] = list(self.components)
        out["loss_history"] = self.loss_history.tolist()
        out["iterations"] = [{k: plain(getattr(it, k)) for k in self._ITERATION} for it in self.iterations]
        out["starts"] = [{k: plain(getattr(st, k)) for k in self._START} for st in self.starts]
        out["n_iterations"] = self.n_iterations
        return out

    @property
    def n_iterations(self) -> int:
        """L-BFGS iterations over all starts."""
        return len(self.iterations)

    def summary(self) -> str:
        """A printable table of the fit and of each component's determination."""
        lines = [
            f"IOC fit: loss {self.loss:.6g}, |grad| {self.grad_norm:.3g}, {self.n_iterations} iterations, "
            f"{self.n_forward} forward solves, {self.wall_time:.3f} s, {self.termination}",
            f"{'component':22} {'value':>12} {'rel. sens.':>11} {'std err':>9}  determined  prior share",
        ]
        for k, name in enumerate(self.components):
            lines.append(
                f"{name:22} {np.exp(self.theta[k]):12.5g} {self.relative_sensitivity[k]:11.3g} "
                f"{self.std_error[k]:9.3g}  {'yes' if self.well_determined[k] else 'NO (flagged)':10}  "
                f"{self.prior_share[k]:.2g}{' (prior-dominated)' if self.prior_dominated[k] else ''}"
            )
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"IOCReport(loss={self.loss:.6g}, iterations={self.n_iterations}, n_forward={self.n_forward}, "
            f"termination={self.termination!r})"
        )


class IOC(_check.Params):
    r"""Inverse optimal control of the emulate tier's reward (eq. 6).

    Parameters
    ----------
    classes : sequence of str
        Obstacle classes whose :math:`R_c^{-1}` is learnt (every class present in the demos;
        each must appear in at least one demo, otherwise it is not identifiable and ``fit``
        raises ValueError naming ``classes``).
    mpc : lfd.MPC, optional
        The planner whose closed-loop paths are fitted (default ``lfd.MPC()``).
    n_starts : int, default 1
        Starts of L-BFGS: the first from ``init``, the others perturbed from it in log space
        (normal, standard deviation ``start_spread``), seeded by ``seed``. The best loss wins.
    seed : int, default 0
    max_iter : int, default 100
        L-BFGS iterations per start.
    gradient : {"exact", "fd"}, default "exact"
        Implicit differentiation of the MPC path, or central differences (step ``fd_step`` in
        log space; ``2 P`` extra forward solves per demo and evaluation).
    init : lfd.Reward or array_like, optional
        Starting reward or log-parameters. Default: from the clearance the demos show (for each
        class the smallest obstacle-demo distance :math:`c`, :math:`r = 3/c^2`,
        :math:`q = \mathrm{geomean}(r)\,e^{-3}`, from :math:`r c^2 = \ln(r/q)`).
    n_threads : int, optional
        Threads of the parallel forward solves (default all cores). Results do not depend on it.
    first_step : float, default 0.3
        Length of the first L-BFGS step in log space (the loss is scaled per start so that the
        steepest-descent step has this length), keeping it out of the flat regions of the loss.
    start_spread : float, default 0.5
    fd_step : float, default 1e-5
    gtol : float, default 1e-9
        Stop when the gradient norm falls below ``gtol`` times the start's gradient norm.
    identifiability_threshold : float, default 1e-2
        Components with a relative profile sensitivity below it are flagged in the report.
    prior_weight : float, default 1e-6
        Weight :math:`w` of a weak Gaussian prior on theta around ``init`` (the clearance-based
        start by default): the objective is :math:`L(\theta) + w\,\ell^2 \lVert \theta -
        \theta_0 \rVert^2`, :math:`\ell` the nominal path's largest coordinate range. It keeps the
        components the demos do not determine (``Q[0]`` along a corridor, ``Q[2]`` in a task whose
        demos detour only in xy) near their start instead of drifting to 1e-9 or 1e15, and moves
        the determined ones by well under 1% (docs/emulate.md). 0 turns it off.

    Attributes
    ----------
    reward_ : lfd.Reward
        The fitted reward (after :meth:`fit`).
    report_ : lfd.IOCReport
        Per-iteration loss, forward solves, gradient norm, termination, wall time and the
        determination of each component.
    """

    def __init__(
        self,
        classes,
        mpc: MPC | None = None,
        n_starts: int = 1,
        seed: int = 0,
        max_iter: int = 100,
        gradient: str = "exact",
        init=None,
        n_threads: int | None = None,
        first_step: float = 0.3,
        start_spread: float = 0.5,
        fd_step: float = 1e-5,
        gtol: float = 1e-9,
        identifiability_threshold: float = 1e-2,
        prior_weight: float = 1e-6,
    ):
        _check.store(self, locals())  # unchanged (scikit-learn's contract); fit checks them

    def _params(self) -> _core.IocParams:
        """The core settings, built and checked once (by the core)."""
        # every other setting as given: the core checks it (init, a Reward or theta, is set below)
        settings = {k: getattr(self, k) for k in self._param_names() if k not in ("classes", "mpc", "init")}
        params = _core.IocParams(self.classes, _mpc(self.mpc)._params(), **settings)
        if self.init is not None:
            params = params.with_init(self._theta(self.init, params.classes, "init"))
        return params

    @staticmethod
    def _theta(value, classes, name: str):
        """Log-parameters from an lfd.Reward (packed by the core, in the order of ``classes``) or
        a 1-D array of them (types here; length and values checked by the core)."""
        if isinstance(value, Reward):
            return _core.reward_to_theta(value._core_reward(), list(classes), name)
        return _check.array(name, value, 1)

    @staticmethod
    def _prepare(demos, nominal):
        """The core's Demos and the nominal path(s), of one dimension."""
        demos = _demo_list(demos)
        noms = _paths(nominal, len(demos), "demo")  # the dimensions: the core's check
        return [d._to_core() for d in demos], noms

    def fit(self, demos, nominal, callback=None) -> Reward:
        """Fits :math:`Q` and each class's :math:`R_c^{-1}` to the demos.

        Parameters
        ----------
        demos : sequence of lfd.Demo
            Each with the nominal's T samples (resample first) and its obstacles; every obstacle
            class must be in ``classes``.
        nominal : array_like (T, p), or a list of them (one per demo)
            The nominal path(s) the MPC plans around (e.g. from GMR).
        callback : callable, optional
            ``callback(iteration)`` after every L-BFGS iteration, with an
            :class:`lfd._core.IocIteration` (attributes ``start``, ``iteration``, ``loss``,
            ``grad_norm``, ``n_forward``, ``elapsed``, ``theta``), on the calling thread with
            the GIL held only for the call. As for :func:`scipy.optimize.minimize`, returning
            True stops the fit after that iteration (the best point so far is kept and the
            report's ``status`` is ``"callback"``); None or False goes on. An exception raised
            in it stops the fit and propagates; so does Ctrl-C between iterations
            (KeyboardInterrupt).

        Returns
        -------
        lfd.Reward
            Also stored as ``reward_``; the report is ``report_``.
        """
        if callback is not None and not callable(callback):
            raise TypeError(f"`callback` must be callable or None, got {type(callback).__name__}")
        params = self._params()
        dm, noms = self._prepare(demos, nominal)
        rep = _core.ioc_fit(dm, noms, params, callback)
        self.reward_ = Reward.from_theta(rep.theta, list(params.classes))
        self.report_ = IOCReport(rep)
        return self.reward_

    def __getattr__(self, name: str):
        # Only reached when the attribute is missing: the fitted ones before fit.
        if name in ("reward_", "report_"):
            raise NotFittedError(f"this IOC is not fitted yet: call fit first (no `{name}`)")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def loss(self, reward, demos, nominal, gradient: str | None = None):
        """The loss :math:`L`, its gradient in theta and :math:`J^\\top J` for a given reward.

        Parameters
        ----------
        reward : lfd.Reward or array_like
            A reward with every class of ``classes``, or log-parameters theta.
        demos, nominal : as in :meth:`fit`
        gradient : {"exact", "fd"}, optional
            Overrides the instance's ``gradient``.

        Returns
        -------
        loss : float
        grad : ndarray, shape (P,)
        jtj : ndarray, shape (P, P)
        """
        params = self._params()
        if gradient is not None:
            params = params.with_gradient(gradient)
        dm, noms = self._prepare(demos, nominal)
        ev = _core.ioc_evaluate(self._theta(reward, params.classes, "reward"), dm, noms, params)
        return ev.loss, ev.gradient, ev.jtj

    def initial_theta(self, demos, nominal) -> np.ndarray:
        """The clearance-based starting log-parameters used when ``init`` is None."""
        params = self._params()
        dm, noms = self._prepare(demos, nominal)
        return _core.ioc_initial_theta(dm, noms, list(params.classes))

    def __repr__(self) -> str:
        return f"IOC(classes={self.classes!r}, n_starts={self.n_starts!r}, seed={self.seed!r})"

