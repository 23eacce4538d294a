"""lfd.IOC follows scikit-learn's estimator contract, and the one progress-callback adaptor of the
bindings (shared by IOC.fit and TaskModel.fit) means the same for both: a callback returning True
stops the fit after that iteration with status "callback", None/False goes on, an exception
(KeyboardInterrupt included) stops it and propagates."""

import numpy as np
import pytest
import sklearn.base

import lfd

TRUTH = lfd.Reward(Q=[200.0, 200.0], R_inv={"marker": [475.8, 8576.3]})


def corridor(n=3, T=60):
    x = np.linspace(0.0, 0.2, T)
    nom = np.column_stack([x, 0.01 * np.sin(10 * x)])
    mpc = lfd.MPC(d_bounds=(-0.03, 0.03))
    demos = []
    for k in range(n):
        ox = 0.07 + 0.03 * k
        obs = [lfd.Obstacle([ox, 0.01 * np.sin(10 * ox) + (-1) ** k * 0.008], "marker")]
        demos.append(lfd.Demo(lfd.plan(nom, obs, TRUTH, mpc).path, obs))
    return nom, demos, mpc


@pytest.fixture(scope="module")
def data():
    return corridor()


def start(data):
    """A start away from the truth, so that the fit takes several iterations."""
    return TRUTH.theta + np.array([0.4, -0.3, 0.5, -0.4])


# ---- scikit-learn's contract ---------------------------------------------------------------------


def test_init_stores_its_arguments_unchanged_and_clone_works():
    mpc = lfd.MPC(horizon=5)
    classes = ("marker",)
    n_starts = np.int64(2)
    ioc = lfd.IOC(classes, mpc=mpc, n_starts=n_starts, gtol=1e-8, init=None)
    params = ioc.get_params()
    assert params["classes"] is classes and params["mpc"] is mpc and params["n_starts"] is n_starts
    assert set(params) == {
        "classes", "mpc", "n_starts", "seed", "max_iter", "gradient", "init", "n_threads",
        "first_step", "start_spread", "fd_step", "gtol", "identifiability_threshold", "prior_weight",
    }  # fmt: skip
    twin = sklearn.base.clone(ioc)  # checks that __init__ stores every argument as given
    assert type(twin) is lfd.IOC and twin is not ioc
    assert twin.get_params()["gtol"] == 1e-8 and twin.get_params()["n_starts"] == 2


def test_init_does_not_validate_fit_does():
    nom, demos, _ = corridor(1)
    for kwargs, name, exc in (
        ({"n_starts": 0}, "n_starts", ValueError),
        ({"gradient": "newton"}, "gradient", ValueError),
        ({"prior_weight": -1.0}, "prior_weight", ValueError),
        ({"max_iter": 2.5}, "max_iter", TypeError),
        ({"seed": 2**64}, "seed", ValueError),
    ):
        ioc = lfd.IOC(["marker"], **kwargs)  # stored, not checked
        assert ioc.get_params()[name] == kwargs[name]
        with pytest.raises(exc, match=f"`{name}`"):
            ioc.fit(demos, nom)


def test_set_params_returns_self_and_rejects_unknown_names():
    ioc = lfd.IOC(["marker"])
    assert ioc.set_params(max_iter=7, seed=3) is ioc
    assert ioc.get_params()["max_iter"] == 7 and ioc.seed == 3
    with pytest.raises(ValueError, match="horizon"):
        ioc.set_params(horizon=3)


def test_not_fitted_raises_not_fitted_error():
    ioc = lfd.IOC(["marker"])
    for name in ("reward_", "report_"):
        with pytest.raises(lfd.NotFittedError, match="not fitted"):
            getattr(ioc, name)
    with pytest.raises(AttributeError):
        ioc.no_such_attribute  # noqa: B018


def test_fitted_attributes_end_in_underscore_and_params_survive_fit(data):
    nom, demos, mpc = data
    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=3, init=start(data))
    before = ioc.get_params()
    reward = ioc.fit(demos, nom)
    assert ioc.get_params() == before
    assert {k for k in vars(ioc) if k not in before} == {"reward_", "report_"}
    assert reward is ioc.reward_ and isinstance(ioc.report_, lfd.IOCReport)
    np.testing.assert_array_equal(ioc.reward_.theta, ioc.report_.theta)
    with pytest.raises(lfd.NotFittedError):
        sklearn.base.clone(ioc).reward_  # noqa: B018


def test_the_report_is_typed_and_plain_as_dict(data):
    nom, demos, mpc = data
    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=3, init=start(data))
    ioc.fit(demos, nom)
    rep = ioc.report_
    assert all(isinstance(it, lfd._core.IocIteration) for it in rep.iterations)
    assert all(isinstance(s, lfd._core.IocStart) for s in rep.starts)
    np.testing.assert_array_equal(rep.loss_history, [it.loss for it in rep.iterations])
    d = rep.to_dict()
    assert d["iterations"][0]["iteration"] == 1 and d["starts"][0]["status"] == rep.status
    assert isinstance(d["theta"], list) and d["n_iterations"] == len(rep.iterations)


def test_a_reward_init_is_packed_by_the_core_in_the_ioc_class_order(data):
    nom, demos, mpc = data
    two = lfd.Reward(Q=[200.0, 200.0], R_inv={"cup": [1.0, 2.0], "marker": [475.8, 8576.3]})
    a = lfd.IOC(["marker"], mpc=mpc).loss(two, demos, nom)
    b = lfd.IOC(["marker"], mpc=mpc).loss(TRUTH, demos, nom)
    assert a[0] == b[0]
    np.testing.assert_array_equal(a[1], b[1])
    with pytest.raises(ValueError, match="`init`.*cup"):
        lfd.IOC(["cup"], init=TRUTH).fit(demos, nom)


# ---- the progress callback (IOC.fit and TaskModel.fit) ---------------------------------------------


def test_ioc_callback_true_stops_after_that_iteration(data):
    nom, demos, mpc = data
    seen = []

    def cb(it):
        seen.append(it.iteration)
        return it.iteration == 2

    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=20, n_starts=2, init=start(data))
    ioc.fit(demos, nom, callback=cb)
    assert seen == [1, 2]
    assert ioc.report_.status == "callback" and len(ioc.report_.starts) == 1
    assert ioc.report_.n_iterations == 2


def test_ioc_callback_none_or_false_goes_on(data):
    nom, demos, mpc = data
    plain = lfd.IOC(["marker"], mpc=mpc, max_iter=4, init=start(data))
    plain.fit(demos, nom)
    for answer in (None, False, 0):
        ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=4, init=start(data))
        ioc.fit(demos, nom, callback=lambda it, a=answer: a)
        assert ioc.report_.n_iterations == plain.report_.n_iterations
        np.testing.assert_array_equal(ioc.report_.theta, plain.report_.theta)
        assert ioc.report_.status == plain.report_.status != "callback"


@pytest.mark.parametrize("exc", [KeyboardInterrupt, ValueError])
def test_ioc_callback_exception_propagates(data, exc):
    nom, demos, mpc = data
    calls = []

    def cb(it):
        calls.append(it.iteration)
        raise exc("from the callback")

    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=20, n_starts=3, init=start(data))
    with pytest.raises(exc, match="from the callback"):
        ioc.fit(demos, nom, callback=cb)
    assert calls == [1]  # the fit stopped at the first iteration
    with pytest.raises(lfd.NotFittedError):
        ioc.report_  # noqa: B018


@pytest.fixture(scope="module")
def task_demos():
    nom, demos, _ = corridor(3)
    return demos


def test_task_callback_true_stops_after_that_iteration(task_demos):
    calls = []

    def cb(i, loss):
        calls.append(i)
        return i >= 2

    m = lfd.TaskModel(mpc=lfd.MPC(horizon=5), max_iter=20).fit(task_demos, callback=cb)
    assert calls == [1, 2]
    assert m.report_["status"] == "callback" and len(m.report_["iterations"]) == 2


def test_task_callback_none_or_false_goes_on(task_demos):
    plain = lfd.TaskModel(mpc=lfd.MPC(horizon=5), max_iter=3).fit(task_demos)
    for answer in (None, False):
        model = lfd.TaskModel(mpc=lfd.MPC(horizon=5), max_iter=3)
        m = model.fit(task_demos, callback=lambda i, loss, a=answer: a)
        assert len(m.report_["iterations"]) == len(plain.report_["iterations"])
        assert m.report_["theta"] == plain.report_["theta"] and m.report_["status"] != "callback"


@pytest.mark.parametrize("exc", [KeyboardInterrupt, ValueError])
def test_task_callback_exception_propagates(task_demos, exc):
    calls = []

    def cb(i, loss):
        calls.append(i)
        raise exc("from the callback")

    with pytest.raises(exc, match="from the callback"):
        lfd.TaskModel(mpc=lfd.MPC(horizon=5), max_iter=20).fit(task_demos, callback=cb)
    assert calls == [1]
