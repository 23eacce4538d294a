"""Each default once (issue 25): the defaults of the Python signatures equal the core's.

The core holds every setting's default (``GmmParams::default``, ``NominalParams::new``,
``MpcParams::default``, ``IocParams::new``); the bindings' settings classes built without the
argument keep it and show it through their getters. These tests read both and compare them, so a
default changed on one side only fails here.
"""

import inspect

import numpy as np
import pytest

import lfd
from lfd import _core


def _defaults(f) -> dict:
    """The defaults of ``f``'s signature, by argument name."""
    params = inspect.signature(f).parameters.items()
    return {k: p.default for k, p in params if p.default is not inspect.Parameter.empty}


def _same(python: dict, core, names) -> None:
    for k in names:
        got = getattr(core, k)
        assert python[k] == got and type(python[k]) is type(got), (k, python[k], got)


def test_gaussian_mixture_defaults_are_the_cores():
    d = _defaults(lfd.GaussianMixture)
    names = ("n_components", "covariance_type", "tol", "reg_covar", "max_iter", "n_init", "init_params",
             "seed")  # fmt: skip
    _same(d, _core.GmmParams(), names)
    assert d["n_threads"] is None and _core.GmmParams().n_threads is None
    for k in ("weights_init", "means_init", "precisions_init", "covariances_init"):
        assert d[k] is None
    inits = {"weights_init", "means_init", "precisions_init", "covariances_init"}
    assert set(d) == {*names, "n_threads", *inits}


def test_the_paper_mixture_has_four_components():
    # Sec. V-A: K = 4
    assert _core.GmmParams().n_components == 4 == _core.NominalParams().n_components


def test_nominal_path_defaults_are_the_cores():
    d = _defaults(lfd.nominal_path)
    core = _core.NominalParams()
    _same(d, core, ("n_components", "exclude_radius", "seed"))
    assert d["n_samples"] is None and core.n_samples is None
    assert d["n_threads"] is None and core.n_threads is None
    assert set(d) == {"n_components", "exclude_radius", "seed", "n_samples", "n_threads"}


def test_mpc_defaults_are_the_cores():
    d = _defaults(lfd.MPC)
    core = _core.Mpc()
    _same(d, core, ("horizon", "lag", "max_iter", "tol", "solver"))
    assert d["u_max"] is None and core.u_max is None
    assert d["d_bounds"] is None and core.d_bounds is None
    assert d["A"] is None and d["B"] is None and core.lag is not None  # the lag dynamics
    assert set(d) == {"horizon", "lag", "u_max", "d_bounds", "A", "B", "max_iter", "tol", "solver"}


def test_mpc_to_dict_of_the_defaults_is_the_cores():
    core = _core.Mpc()
    want = dict(horizon=core.horizon, lag=core.lag, u_max=None, d_bounds=None, A=None, B=None,
                max_iter=core.max_iter, tol=core.tol, solver=core.solver)  # fmt: skip
    assert lfd.MPC().to_dict() == want


def test_ioc_defaults_are_the_cores():
    d = _defaults(lfd.IOC)
    core = _core.IocParams(["marker"], _core.Mpc())
    names = ("n_starts", "seed", "max_iter", "gradient", "first_step", "start_spread", "fd_step", "gtol",
             "identifiability_threshold", "prior_weight")  # fmt: skip
    _same(d, core, names)
    assert d["n_threads"] is None and core.n_threads is None
    assert d["init"] is None and core.init is None
    assert d["mpc"] is None  # lfd.MPC(), whose defaults are the core's (above)
    assert set(d) == {*names, "n_threads", "init", "mpc"}


@pytest.mark.parametrize(
    "make",
    [
        lambda: lfd.GaussianMixture()._core_params(),
        lambda: lfd.MPC()._params(),
        lambda: lfd.IOC(["marker"])._params(),
    ],
    ids=["GaussianMixture", "MPC", "IOC"],
)
def test_the_python_defaults_build_the_core_defaults(make):
    # what the Python defaults build reads back as the core's own defaults, getter by getter
    p = make()
    bare = {
        "GmmParams": lambda: _core.GmmParams(),
        "Mpc": lambda: _core.Mpc(),
        "IocParams": lambda: _core.IocParams(["marker"], _core.Mpc()),
    }[type(p).__name__]()
    members = inspect.getmembers(type(p))
    names = [k for k, v in members if inspect.isdatadescriptor(v) and not k.startswith("_")]
    assert names
    for k in names:
        assert getattr(p, k) == getattr(bare, k), k


def test_online_planner_phase_gain_default_is_the_cores():
    d = _defaults(lfd.OnlinePlanner)
    nominal = np.c_[np.linspace(0.0, 0.2, 11), np.zeros(11)]
    reward = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3]})
    core = _core.OnlinePlanner(nominal, reward._core_reward(), _core.Mpc(), d["max_obstacles"], d["dt"])
    assert d["phase_gain"] == core.phase_gain
    assert lfd.OnlinePlanner(nominal, reward)._inner.phase_gain == core.phase_gain
