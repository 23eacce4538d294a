"""Every public entry point fed generated arguments: allowed exceptions only, finite out for finite in.

Sizes (counts, steps, samples, iterations) are drawn small or from the edges that must be rejected
(negative, bool, >= 2**63): sizes that are valid but huge belong to the memory-limit tests, which
run in a subprocess (test_fuzz_system.py).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lfd

from ._fuzz import arrays, check, examples, paths, reals

SAFE_INT_EDGES = [-(2**63), -1, 0, 1, 2, 3, 2**63, 2**64, 10**30, True, np.int64(4)]


def sizes(lo=-2, hi=12):
    return st.one_of(st.integers(lo, hi), st.sampled_from(SAFE_INT_EDGES))


def mostly(valid, anything):
    """Valid values three times out of four, anything else otherwise."""
    return st.one_of(valid, valid, valid, anything)


def opt(s):
    return st.one_of(st.none(), s)


def spans():
    """Durations / times: moderate positive values, or ones that must be rejected."""
    return st.one_of(st.floats(1e-2, 10.0), st.sampled_from([0.0, -1.0, math.nan, math.inf, -math.inf]))


X0 = np.random.default_rng(0).normal(size=(40, 2))
GMM = lfd.GaussianMixture(2, seed=0).fit(X0)
NOM = np.column_stack([np.linspace(0, 0.26, 25), 0.006 * np.sin(np.linspace(0, np.pi, 25))])
REWARD = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3], "cup": [300.0, 300.0]})
DMP = lfd.DMP(n_basis=15).fit(NOM, dt=0.04)


# ---- mimic --------------------------------------------------------------------------------------


@examples(60)
@given(
    k=sizes(),
    cov=st.sampled_from(["full", "diag", "spherical", 3]),
    tol=reals(),
    reg=reals(),
    max_iter=sizes(),
    n_init=sizes(-1, 3),
    init=st.sampled_from(["kmeans", "random", ""]),
    seed=st.one_of(st.integers(0, 5), st.sampled_from([-1, 2**64 - 1, 2**64, True])),
    threads=opt(sizes(-1, 4)),
    X=arrays(max_side=12),
    w=opt(arrays(max_dims=1, max_side=12)),
)
def test_gaussian_mixture_fit(k, cov, tol, reg, max_iter, n_init, init, seed, threads, X, w):
    ok, g = check(
        lfd.GaussianMixture,
        k,
        covariance_type=cov,
        tol=tol,
        reg_covar=reg,
        max_iter=max_iter,
        n_init=n_init,
        init_params=init,
        seed=seed,
        n_threads=threads,
    )
    if ok:
        ok, g = check(g.fit, X, w)
    if ok:
        check(g.predict_proba, X)


@examples(80)
@given(X=arrays(max_side=10, moderate=True))
def test_gaussian_mixture_predict_score_moderate(X):
    for f in (GMM.predict, GMM.predict_proba, GMM.score_samples, GMM.score, GMM.bic):
        check(f, X)


@examples(80)
@given(X=arrays(max_side=10))
@example(X=np.array([[1e155, 0.0]]))
def test_gaussian_mixture_predict_score_extreme(X):
    for f in (GMM.predict, GMM.predict_proba, GMM.score_samples):
        check(f, X)


@examples(60)
@given(n=sizes(-2, 50), seed=opt(st.sampled_from([0, 1, -1, 2**64 - 1, 2**64, 1.5, True])))
def test_gaussian_mixture_sample(n, seed):
    ok, r = check(GMM.sample, n, seed)
    if ok:
        assert r[0].shape == (n, 2) and r[1].shape == (n,)


@examples(60)
@given(
    x=arrays(max_dims=2, max_side=6, moderate=True),
    dims=st.one_of(st.sampled_from([0, 1, (0,), (1,), (0, 1), (), (2,), -1, True, "0", (0, 0)]), sizes()),
)
def test_gaussian_mixture_regress_moderate(x, dims):
    check(GMM.regress, x, dims)


@examples(60)
@given(x=arrays(max_dims=2, max_side=6))
@example(x=np.array([1e155]))
def test_gaussian_mixture_regress_extreme(x):
    check(GMM.regress, x, (0,))


@examples(80)
@given(
    w=arrays(max_dims=1, max_side=3),
    m=arrays(max_dims=2, max_side=3),
    c=arrays(max_side=3),
    cov=st.sampled_from(["full", "diag", "tied"]),
)
@example(w=np.array([1.0]), m=np.array([[0.0]]), c=np.array([[5e-324]]), cov="diag")
def test_gaussian_mixture_from_parameters(w, m, c, cov):
    ok, g = check(lfd.GaussianMixture.from_parameters, w, m, c, cov)
    if ok:
        assert all(np.all(np.isfinite(a)) for a in (g.precisions_, g.precisions_cholesky_))
        check(g.predict_proba, np.zeros((2, g.n_features_in_)))


@examples(40)
@given(
    demos=st.lists(
        st.one_of(paths(2, max_len=15), paths(3, max_len=15), arrays(max_side=6)), min_size=0, max_size=3
    ),
    k=sizes(),
    r=reals(),
    seed=st.sampled_from([0, 3, -1, 2**64]),
    n=opt(sizes(-1, 30)),
)
def test_nominal_path(demos, k, r, seed, n):
    ok, res = check(lfd.nominal_path, demos, n_components=k, exclude_radius=r, seed=seed, n_samples=n)
    if ok:
        assert res.mean.shape[0] == (n or len(demos[0]))


# ---- imitate ------------------------------------------------------------------------------------


@examples(60)
@given(
    n_basis=mostly(st.integers(1, 30), sizes()),
    form=mostly(st.sampled_from(["2013", "2002", "plain"]), st.sampled_from(["x", 2013])),
    az=mostly(st.floats(1.0, 50.0), reals()),
    bz=opt(mostly(st.floats(1.0, 20.0), reals())),
    reg=mostly(st.sampled_from(["lwr", "ls"]), st.sampled_from([1, "svd"])),
    ridge=mostly(st.floats(0.0, 1.0), reals()),
    path=st.one_of(paths(2), paths(1), arrays()),
    dt=st.one_of(st.floats(1e-3, 0.1), st.sampled_from([0.0, -1.0, math.nan, math.inf, 1e-300])),
)
def test_dmp_fit(n_basis, form, az, bz, reg, ridge, path, dt):
    ok, d = check(
        lfd.DMP,
        n_basis=n_basis,
        formulation=form,
        alpha_z=az,
        beta_z=bz,
        regression=reg,
        ridge=ridge,
    )
    if not ok:
        return
    ok, d = check(d.fit, path, dt)
    if ok and isinstance(path, np.ndarray) and path.size and np.all(np.abs(path) < 1e6):
        check(d.rollout, n_steps=20)


@examples(80)
@given(
    start=opt(arrays(max_dims=1, max_side=3, moderate=True)),
    goal=opt(arrays(max_dims=1, max_side=3, moderate=True)),
    duration=opt(spans()),
    n_steps=opt(sizes(-1, 200)),
    t_end=opt(spans()),
    v0=opt(arrays(max_dims=1, max_side=3, moderate=True)),
)
def test_dmp_rollout(start, goal, duration, n_steps, t_end, v0):
    if duration is not None and t_end is not None and t_end > 50 * duration:
        t_end = duration  # keep the default step count small (sizes are the memory tests' domain)
    check(DMP.rollout, start, goal, duration, n_steps, t_end=t_end, start_velocity=v0)


@examples(60)
@given(
    starts=arrays(max_dims=2, max_side=4, moderate=True),
    goals=arrays(max_dims=2, max_side=4, moderate=True),
    n_steps=opt(sizes(-1, 50)),
)
def test_dmp_rollout_batch(starts, goals, n_steps):
    check(DMP.rollout_batch, starts, goals, n_steps=n_steps)


@examples(80)
@given(s=arrays(max_dims=1, max_side=10, moderate=True))
def test_dmp_forcing_moderate(s):
    check(DMP.forcing, s)


@examples(80)
@given(s=arrays(max_dims=1, max_side=10))
@example(s=np.array([1e300]))
def test_dmp_forcing_extreme(s):
    check(DMP.forcing, s)


@examples(80)
@given(t=arrays(max_dims=2, max_side=5), duration=opt(reals()))
def test_dmp_phase(t, duration):
    check(DMP.phase, t, duration)


# ---- emulate ------------------------------------------------------------------------------------


@examples(80)
@given(
    pos=arrays(max_dims=2, max_side=4),
    cls=st.sampled_from(["cup", "", 3, None, "marker"]),
    pts=arrays(max_side=6),
)
def test_obstacle_and_demo(pos, cls, pts):
    ok, o = check(lfd.Obstacle, pos, cls)
    check(lfd.Demo, pts, [o] if ok else [pos])


def positive2():
    return st.one_of(
        hnp.arrays(np.float64, (2,), elements=st.floats(1e-3, 1e4)), arrays(max_dims=2, max_side=3)
    )


@examples(80)
@given(q=positive2(), r=positive2(), x=arrays(shape=(2,), moderate=True), o=arrays(shape=(2,), moderate=True))
def test_reward_moderate(q, r, x, o):
    ok, rw = check(lfd.Reward, q, {"cup": r})
    ok2, obs = check(lfd.Obstacle, o, "cup")
    if not (ok and rw.dim == 2 and ok2):
        return
    obs = [obs]
    for f in (rw.value, rw.gradient, rw.hessian, rw.theta_gradient, rw.mixed):
        check(f, x, np.zeros(2), obs)


@examples(80)
@given(x=arrays(shape=(2,)), o=arrays(shape=(2,)))
@example(x=np.array([1e200, 0.0]), o=np.array([0.0, 0.0]))
def test_reward_extreme(x, o):
    ok, obs = check(lfd.Obstacle, o, "cup")
    if not ok:
        return
    for f in (REWARD.value, REWARD.gradient, REWARD.hessian, REWARD.theta_gradient, REWARD.mixed):
        check(f, x, np.zeros(2), [obs])


def mpcs():
    return st.builds(
        dict,
        horizon=mostly(st.integers(1, 12), sizes(-1, 12)),
        lag=mostly(st.floats(0, 0.99), reals()),
        u_max=opt(mostly(st.floats(1e-3, 1.0), reals())),
        max_iter=mostly(st.integers(1, 30), sizes(-1, 30)),
        tol=mostly(
            st.sampled_from([1e-16, 1e-12, 1e-8, 1e-3]), st.one_of(st.sampled_from([0.0, -1.0]), reals())
        ),
        solver=mostly(st.sampled_from(["newton", "lbfgs"]), st.just("bfgs")),
        d_bounds=opt(
            st.sampled_from(
                [
                    (-0.02, 0.02),
                    (-0.005, 0.005),
                    (-0.02, 0.02),
                    (0.02, -0.02),
                    (-1.0, 1.0),
                    (0.0, 0.0),
                    (math.nan, 1.0),
                    ([-0.01], [0.01]),
                    "x",
                ]
            )
        ),
    )


@examples(60)
@given(
    mpc=mpcs(),
    nominal=st.one_of(st.just(NOM), paths(2, max_len=25), arrays(max_side=6)),
    at=st.integers(0, 24),
    dy=st.floats(-0.01, 0.01),
    cls=st.sampled_from(["marker", "cup", "box"]),
)
def test_plan(mpc, nominal, at, dy, cls):
    ok, m = check(lfd.MPC, **mpc)
    if not ok:
        return
    centre = NOM[at] + [0.0, dy]
    check(lfd.plan, nominal, [lfd.Obstacle(centre, cls)], REWARD, m)


@examples(40)
@given(mpc=mpcs(), n_env=st.integers(0, 4), threads=opt(sizes(-1, 4)), seed=st.integers(0, 1000))
def test_plan_batch(mpc, n_env, threads, seed):
    ok, m = check(lfd.MPC, **mpc)
    if not ok:
        return
    rng = np.random.default_rng(seed)
    envs = [[lfd.Obstacle(NOM[rng.integers(25)] + rng.normal(0, 0.01, 2), "marker")] for _ in range(n_env)]
    check(lfd.plan_batch, NOM, envs, REWARD, m, n_threads=threads)


@examples(25)
@given(
    noise=st.floats(0, 0.003),
    max_iter=sizes(-1, 3),
    n_starts=sizes(-1, 2),
    init=opt(st.one_of(arrays(max_dims=1, max_side=6), st.just(REWARD))),
    grad=st.sampled_from(["exact", "fd", "x"]),
    seed=st.integers(0, 100),
)
def test_ioc_fit(noise, max_iter, n_starts, init, grad, seed):
    rng = np.random.default_rng(seed)
    obs = [lfd.Obstacle(NOM[12] + [0.0, 0.004], "marker")]
    paths_ = [
        lfd.plan(NOM, obs, REWARD, lfd.MPC(horizon=5)).path + rng.normal(0, noise, NOM.shape)
        for _ in range(2)
    ]
    demos = [lfd.Demo(p, obs) for p in paths_]
    ok, ioc = check(
        lfd.IOC,
        ["marker"],
        mpc=lfd.MPC(horizon=5),
        n_starts=n_starts,
        max_iter=max_iter,
        init=init,
        gradient=grad,
    )
    if ok:
        check(ioc.fit, demos, NOM)


# ---- the task model -----------------------------------------------------------------------------


def _demos(seed, n=2, t=20):
    rng = np.random.default_rng(seed)
    obs = [lfd.Obstacle(NOM[12] + [0.0, 0.004], "marker")]
    base = lfd.plan(NOM[:: max(1, 25 // t)], obs, REWARD, lfd.MPC(horizon=5)).path
    return [lfd.Demo(base + rng.normal(0, 1e-3, base.shape), obs) for _ in range(n)]


MODEL = lfd.TaskModel(max_iter=2, mpc=lfd.MPC(horizon=5)).fit(_demos(0))


@examples(20)
@given(
    k=sizes(-1, 4),
    r=st.one_of(st.floats(0, 0.01), reals()),
    n=opt(sizes(-1, 30)),
    seed=st.integers(0, 50),
    max_iter=sizes(-1, 2),
    n_demos=st.integers(1, 3),
)
def test_task_model_fit(k, r, n, seed, max_iter, n_demos):
    ok, m = check(
        lfd.TaskModel,
        n_components=k,
        exclude_radius=r,
        n_samples=n,
        max_iter=max_iter,
        mpc=lfd.MPC(horizon=5),
        seed=seed,
    )
    if ok:
        check(m.fit, _demos(seed, n_demos))


@examples(60)
@given(
    start=opt(arrays(max_dims=1, max_side=3, moderate=True)),
    goal=opt(arrays(max_dims=1, max_side=3, moderate=True)),
    pos=arrays(shape=(2,), moderate=True),
    cls=st.sampled_from(["marker", "cup"]),
)
def test_task_model_reproduce(start, goal, pos, cls):
    ok, obs = check(lfd.Obstacle, pos, cls)
    check(MODEL.reproduce, start, goal, [obs] if ok else [pos])
    check(MODEL.nominal_for, start, goal)


@examples(40)
@given(
    starts=arrays(max_dims=2, max_side=3, moderate=True),
    goals=arrays(max_dims=2, max_side=3, moderate=True),
    n=st.integers(0, 3),
)
def test_task_model_reproduce_batch_and_score(starts, goals, n):
    envs = [[lfd.Obstacle(NOM[12] + [0.0, 0.003 * i], "marker")] for i in range(n)]
    check(MODEL.reproduce_batch, starts, goals, envs)
    check(MODEL.score, _demos(1, max(n, 1)), goals if n else None)


@examples(40)
@given(
    pts=st.lists(arrays(max_side=5, moderate=True), min_size=0, max_size=3),
    suffix=st.sampled_from([".json", ".npz"]),
)
def test_save_and_load_demos(tmp_path_factory, pts, suffix):
    demos = [d for d in (check(lfd.Demo, p) for p in pts) if d[0]]
    path = tmp_path_factory.mktemp("io") / f"d{suffix}"
    ok, _ = check(lfd.io.save_demos, path, [d for _, d in demos])
    if ok:
        ok, back = check(lfd.io.load_demos, path)
        if ok:
            assert len(back) == len(demos)
            for (_, a), b in zip(demos, back):
                np.testing.assert_array_equal(a.points, b.points)
