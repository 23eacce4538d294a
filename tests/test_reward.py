"""lfd.Reward: the paper's eq. (5), its analytic derivatives and its validation."""

import pickle

import numpy as np
import pytest

import lfd

RINV = {"marker": [475.8, 8576.3, 1200.0], "cup": [3000.0, 900.0, 2000.0]}


def make(p=2):
    return lfd.Reward(Q=[200.0, 150.0, 120.0][:p], R_inv={c: v[:p] for c, v in RINV.items()})


def ref_value(q, rinv, x, xn, obstacles):
    """Eq. (5) written out in numpy (independent of the Rust core)."""
    u = x - xn
    v = -u @ np.diag(q) @ u
    for o in obstacles:
        d = x - o.position
        v -= np.exp(-d @ np.diag(rinv[o.cls]) @ d)
    return v


def random_case(rng, p):
    x = rng.uniform(-0.05, 0.05, p)
    xn = rng.uniform(-0.05, 0.05, p)
    obs = [
        lfd.Obstacle(x + rng.normal(0, 0.02, p), "marker"),
        lfd.Obstacle(x + rng.normal(0, 0.02, p), "cup"),
        lfd.Obstacle(x + rng.normal(0, 0.02, p), "marker"),
    ]
    return x, xn, obs


def central(f, x, h):
    out = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        out.append((f(x + e) - f(x - e)) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("p", [2, 3])
def test_value_matches_numpy_formula(p):
    r = make(p)
    rng = np.random.default_rng(p)
    for _ in range(50):
        x, xn, obs = random_case(rng, p)
        ref = ref_value(r.Q, r.R_inv, x, xn, obs)
        assert r.value(x, xn, obs) == pytest.approx(ref, rel=1e-13, abs=1e-15)


@pytest.mark.parametrize("p", [2, 3])
def test_gradient_and_hessian_equal_central_differences(p):
    # step 1e-6 m; gradient within 1e-6 relative (+1e-6 absolute), Hessian within 1e-5 (+1e-4)
    r = make(p)
    rng = np.random.default_rng(10 + p)
    for _ in range(30):
        x, xn, obs = random_case(rng, p)
        g = r.gradient(x, xn, obs)
        fd = central(lambda y, xn=xn, obs=obs: ref_value(r.Q, r.R_inv, y, xn, obs), x, 1e-6)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)
        h = r.hessian(x, xn, obs)
        fdh = np.array(central(lambda y, xn=xn, obs=obs: r.gradient(y, xn, obs), x, 1e-6)).T
        np.testing.assert_allclose(h, fdh, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(h, h.T, rtol=0, atol=1e-12)


@pytest.mark.parametrize("p", [2, 3])
def test_theta_derivatives_equal_central_differences(p):
    r = make(p)
    classes = r.classes
    rng = np.random.default_rng(20 + p)
    for _ in range(20):
        x, xn, obs = random_case(rng, p)
        th = r.theta

        def val(t, x=x, xn=xn, obs=obs):
            rr = lfd.Reward.from_theta(t, classes)
            return ref_value(rr.Q, rr.R_inv, x, xn, obs)

        np.testing.assert_allclose(r.theta_gradient(x, xn, obs), central(val, th, 1e-6), rtol=1e-6, atol=1e-8)
        def grad(t, x=x, xn=xn, obs=obs):
            return lfd.Reward.from_theta(t, classes).gradient(x, xn, obs)

        fd = np.array(central(grad, th, 1e-6)).T
        np.testing.assert_allclose(r.mixed(x, xn, obs), fd, rtol=1e-6, atol=1e-5)


def test_far_obstacles_vanish_and_no_obstacle_is_the_quadratic():
    r = make(2)
    x, xn = np.array([0.01, 0.02]), np.array([0.0, 0.0])
    assert r.value(x, xn) == pytest.approx(-(200 * 1e-4 + 150 * 4e-4), rel=1e-14)
    far = [lfd.Obstacle([5.0, 5.0], "cup")]
    assert r.value(x, xn, far) == r.value(x, xn)
    np.testing.assert_array_equal(r.gradient(x, xn), [-2 * 200 * 0.01, -2 * 150 * 0.02])


def test_matrices_theta_and_serialisation():
    a = lfd.Reward(Q=np.diag([200.0, 200.0]), R_inv={"marker": np.diag([475.8, 8576.3])})
    b = lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8, 8576.3]})
    assert a == b and hash(a) == hash(b)
    assert a.classes == ("marker",) and a.dim == 2
    np.testing.assert_allclose(a.theta, np.log([200, 200, 475.8, 8576.3]), rtol=1e-15)
    c = lfd.Reward.from_theta(a.theta, ["marker"])
    np.testing.assert_allclose(c.Q, a.Q, rtol=1e-14)
    np.testing.assert_allclose(c.R_inv["marker"], a.R_inv["marker"], rtol=1e-14)
    assert lfd.Reward.from_dict(a.to_dict()) == a
    assert pickle.loads(pickle.dumps(a)) == a
    assert "marker" in repr(a)


def test_the_core_checks_each_diagonal_once_naming_it():
    """Q and every R_inv[c] are checked by the core's Reward (shape, diagonal, p, finite, positive)."""
    r = lfd.Reward(Q=[2.0, 3.0], R_inv={"cup": np.diag([4.0, 5.0]), "box": [6.0, 7.0]})
    assert r.classes == ("cup", "box")
    np.testing.assert_array_equal(r.R_inv["cup"], [4.0, 5.0])
    np.testing.assert_array_equal(r.theta, np.log([2.0, 3.0, 4.0, 5.0, 6.0, 7.0]))
    cases = [
        ({"cup": [[4.0, 1.0], [0.0, 5.0]]}, 'R_inv\\["cup"\\].*diagonal'),
        ({"cup": [[4.0, 0.0, 0.0], [0.0, 5.0, 0.0]]}, 'R_inv\\["cup"\\].*\\(2, 3\\)'),
        ({"cup": np.diag([1.0, 2.0, 3.0])}, 'R_inv\\["cup"\\].*\\(2,\\)'),
        ({"cup": [[[1.0]]]}, 'R_inv\\["cup"\\]'),
        ({"cup": [1.0, 1.0], "box": [1.0, -2.0]}, 'R_inv\\["box"\\].*positive'),
        ({"": [1.0, 1.0]}, "`R_inv`.*non-empty"),
    ]
    for r_inv, match in cases:
        with pytest.raises(ValueError, match=match):
            lfd.Reward(Q=[1.0, 1.0], R_inv=r_inv)
    with pytest.raises(ValueError, match="`Q`.*diagonal"):
        lfd.Reward(Q=[[1.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(TypeError, match='R_inv\\["cup"\\]'):
        lfd.Reward(Q=[1.0, 1.0], R_inv={"cup": "ab"})
    # a copy: the caller's arrays stay writable and unchanged; the reward's are read-only
    q = np.array([1.0, 2.0])
    r = lfd.Reward(Q=q)
    q[0] = 5.0
    assert r.Q[0] == 1.0 and not r.Q.flags.writeable


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="`Q`"):
        lfd.Reward(Q=[200, 0], R_inv={})
    with pytest.raises(ValueError, match="`Q`"):
        lfd.Reward(Q=[200, -1], R_inv={})
    with pytest.raises(ValueError, match="`Q`"):
        lfd.Reward(Q=[200, np.nan], R_inv={})
    with pytest.raises(ValueError, match="`Q`"):
        lfd.Reward(Q=[[1, 2], [0, 1]], R_inv={})
    with pytest.raises(ValueError, match="`Q`"):
        lfd.Reward(Q=[1, 2, 3, 4], R_inv={})
    with pytest.raises(ValueError, match='R_inv\\["cup"\\]'):
        lfd.Reward(Q=[1, 1], R_inv={"cup": [1, 0]})
    with pytest.raises(ValueError, match='R_inv\\["cup"\\]'):
        lfd.Reward(Q=[1, 1], R_inv={"cup": [1, np.inf]})
    with pytest.raises(ValueError, match='R_inv\\["cup"\\]'):
        lfd.Reward(Q=[1, 1], R_inv={"cup": [1, 1, 1]})
    with pytest.raises(TypeError, match="R_inv"):
        lfd.Reward(Q=[1, 1], R_inv=[1, 1])
    with pytest.raises(TypeError, match="R_inv"):
        lfd.Reward(Q=[1, 1], R_inv={3: [1, 1]})
    with pytest.raises(TypeError, match="`Q`"):
        lfd.Reward(Q="abc", R_inv={})
    r = make(2)
    with pytest.raises(ValueError, match="`obstacles`.*box"):
        r.value([0, 0], [0, 0], [lfd.Obstacle([0, 0], "box")])
    with pytest.raises(ValueError, match="`obstacles`"):
        r.value([0, 0], [0, 0], [lfd.Obstacle([0, 0, 0], "cup")])
    with pytest.raises(TypeError, match="`obstacles`"):
        r.value([0, 0], [0, 0], [(0, 0)])
    with pytest.raises(ValueError, match="`x`"):
        r.value([0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match="`nominal_point`"):
        r.gradient([0, 0], [0])
    with pytest.raises(ValueError, match="`theta`"):
        lfd.Reward.from_theta([0.0] * 5, ["cup"])
    with pytest.raises(ValueError, match="`theta`"):
        lfd.Reward.from_theta([0.0, np.nan, 0.0, 0.0], ["cup"])
