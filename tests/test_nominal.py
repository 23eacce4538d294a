"""lfd.nominal_path: the mimic tier on lfd.Demo objects (resampling, exclusion near obstacles).

References: the same pipeline written out with lfd.GaussianMixture and numpy (stacking, weights,
np.interp resampling), and the paper's claim (Sec. V-A) that leaving out the points near
obstacles recovers the underlying nominal path better.
"""

import pickle

import numpy as np
import pytest

import lfd
from conftest import lasa_demos


def _demos(shape):
    return [lfd.Demo(pos) for pos, _, _ in lasa_demos(shape)]


def _stack(demos, T):
    t = np.arange(T) / (T - 1)
    return t, np.vstack([np.column_stack([t, d.points]) for d in demos])


def test_equals_the_pipeline_written_out():
    demos = _demos("Sshape")
    res = lfd.nominal_path(demos, n_components=4, seed=3)
    mean, cov = res  # unpacks as a pair
    t, X = _stack(demos, 1000)
    g = lfd.GaussianMixture(4, seed=3).fit(X)
    m_ref, c_ref = g.regress(t)
    np.testing.assert_array_equal(res.times, t)
    np.testing.assert_array_equal(mean, m_ref)
    np.testing.assert_array_equal(cov, c_ref)
    np.testing.assert_array_equal(res.gmm.means_, g.means_)
    np.testing.assert_array_equal(res.gmm.lower_bounds_, g.lower_bounds_)
    assert res.n_excluded == 0 and mean.shape == (1000, 2) and cov.shape == (1000, 2, 2)


def test_exclusion_equals_zero_weights_and_removal():
    demos = _demos("GShape")
    c = demos[2].points[400]
    demos[2] = lfd.Demo(demos[2].points, [lfd.Obstacle(c, "marker")])
    demos[5] = lfd.Demo(demos[5].points, [lfd.Obstacle(demos[5].points[700] + 1.0, "cup")])
    r = 3.0
    res = lfd.nominal_path(demos, n_components=5, exclude_radius=r, seed=1)
    t, X = _stack(demos, 1000)
    w = np.ones(len(X))
    for i, d in enumerate(demos):
        for o in d.obstacles:
            near = np.linalg.norm(d.points - o.position, axis=1) < r
            w[i * 1000 : (i + 1) * 1000][near] = 0.0
    assert res.n_excluded == int((w == 0).sum()) > 0
    g = lfd.GaussianMixture(5, seed=1).fit(X, sample_weight=w)
    h = lfd.GaussianMixture(5, seed=1).fit(X[w > 0])
    np.testing.assert_array_equal(res.gmm.means_, g.means_)
    np.testing.assert_array_equal(res.gmm.means_, h.means_)
    np.testing.assert_array_equal(res.mean, g.regress(t)[0])


@pytest.mark.parametrize("k", [4, 6])
def test_exclusion_recovers_the_nominal_path_near_an_obstacle(k):
    """The paper's Sec. V-A: seven noisy demos of a straight nominal path, three of which swerve
    5 mm around an obstacle placed on it. Without exclusion the GMR path is pulled about 3/7 of
    the swerve towards them; leaving out the points within 10 mm of the obstacle recovers the
    path as well as the fit of the undisturbed demos does."""
    rng = np.random.default_rng(0)
    s = np.arange(400) / 399
    line = np.column_stack([100.0 * s, 20.0 * s])
    normal = np.array([-20.0, 100.0]) / np.hypot(20.0, 100.0)
    bump = 5.0 * np.exp(-(((s - 0.5) / 0.03) ** 2))
    clean, demos = [], []
    for i in range(7):
        p = line + 0.2 * rng.normal(size=line.shape)
        clean.append(lfd.Demo(p))
        if i < 3:
            demos.append(lfd.Demo(p + bump[:, None] * normal, [lfd.Obstacle(line[200], "marker")]))
        else:
            demos.append(lfd.Demo(p))
    win = slice(150, 250)

    def err(path):
        return np.abs(path[win] - line[win]).max()

    plain = lfd.nominal_path(demos, n_components=k).mean
    excl = lfd.nominal_path(demos, n_components=k, exclude_radius=10.0)
    ref = lfd.nominal_path(clean, n_components=k).mean
    assert excl.n_excluded > 0
    assert err(plain) > 1.0
    assert err(excl.mean) < 0.05
    assert err(excl.mean) < 2.0 * max(err(ref), 0.01)


def test_unequal_lengths_are_resampled_linearly():
    """Demos of 1000, 500 and 733 samples: resampled by linear interpolation in normalised time
    (as np.interp does) to the first demo's length, or to n_samples."""
    pos = [p for p, _, _ in lasa_demos("CShape")[:3]]
    src = [pos[0], pos[1][::2], None]
    s3 = np.arange(733) / 732
    s0 = np.arange(1000) / 999
    src[2] = np.column_stack([np.interp(s3, s0, pos[2][:, j]) for j in range(2)])
    demos = [lfd.Demo(p) for p in src]

    def interp(p, T):
        a, b = np.arange(len(p)) / (len(p) - 1), np.arange(T) / (T - 1)
        return np.column_stack([np.interp(b, a, p[:, j]) for j in range(p.shape[1])])

    for T in (None, 200):
        res = lfd.nominal_path(demos, n_components=4, seed=2, n_samples=T)
        TT = 1000 if T is None else T
        t = np.arange(TT) / (TT - 1)
        X = np.vstack([np.column_stack([t, interp(p, TT)]) for p in src])
        g = lfd.GaussianMixture(4, seed=2).fit(X)
        assert res.mean.shape == (TT, 2)
        np.testing.assert_allclose(res.gmm.means_, g.means_, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.mean, g.regress(t)[0], rtol=1e-9, atol=1e-9)


def test_three_dimensional_demos():
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, 300)
    base = np.column_stack([np.cos(3 * s), np.sin(3 * s), s])
    demos = [lfd.Demo(base + 0.01 * rng.normal(size=base.shape)) for _ in range(5)]
    mean, cov = lfd.nominal_path(demos, n_components=6)
    assert mean.shape == (300, 3) and cov.shape == (300, 3, 3)
    assert np.abs(mean - base).max() < 0.05


def test_result_pickles():
    res = lfd.nominal_path(_demos("Worm")[:3], n_components=3)
    r2 = pickle.loads(pickle.dumps(res))
    np.testing.assert_array_equal(r2.mean, res.mean)
    np.testing.assert_array_equal(r2.cov, res.cov)
    np.testing.assert_array_equal(r2.gmm.covariances_, res.gmm.covariances_)
    assert r2.n_excluded == res.n_excluded and "NominalPath" in repr(r2)


def test_bad_arguments():
    demos = _demos("Leaf_1")[:2]
    with pytest.raises(ValueError, match="`demos` is empty"):
        lfd.nominal_path([])
    with pytest.raises(TypeError, match="`demos`"):
        lfd.nominal_path(demos[0])
    with pytest.raises(TypeError, match="`demos`"):
        lfd.nominal_path([demos[0], "demo"])
    with pytest.raises(ValueError, match="`demos`: demo 1 has dimension 3"):
        lfd.nominal_path([demos[0], lfd.Demo(np.zeros((10, 3)))])
    with pytest.raises(ValueError, match="`exclude_radius`"):
        lfd.nominal_path(demos, exclude_radius=-1.0)
    with pytest.raises(ValueError, match="`n_samples`"):
        lfd.nominal_path(demos, n_samples=1)
    with pytest.raises(ValueError, match="`n_components`"):
        lfd.nominal_path(demos, n_components=0)
    far = [lfd.Demo(d.points, [lfd.Obstacle(d.points[0], "marker")]) for d in demos]
    with pytest.raises(ValueError, match="`exclude_radius`.*every point"):
        lfd.nominal_path(far, exclude_radius=1e6)
    with pytest.raises(ValueError, match="n_components.*exclude_radius"):
        lfd.nominal_path(far, n_components=4, exclude_radius=1e-9, n_samples=2)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_auto_components_bring_the_nominal_closer_to_the_truth(name):
    """BIC-chosen K against the paper's K = 4: rms distance to the scenarios' true nominal path.

    Measured (exclude_radius 0.03, seeds 0-3): corridor 1.87 mm (K = 4) vs 1.63 mm (auto),
    sweep 2.65 vs 2.20 mm; seeds 0-7 are in the report of issue 9.
    """
    from lfd.task import AUTO_COMPONENTS, select_n_components

    rms = {"4": [], "auto": []}
    for seed in range(4):
        sc = getattr(lfd.paper.scenarios, name)(seed)
        k, bic = select_n_components(sc.train, exclude_radius=0.03, seed=0)
        assert k in AUTO_COMPONENTS and bic[k] == min(bic.values())
        assert select_n_components(sc.train, exclude_radius=0.03, seed=0) == (k, bic)  # deterministic
        for key, kk in (("4", 4), ("auto", k)):
            nom = lfd.nominal_path(sc.train, n_components=kk, exclude_radius=0.03, seed=0).mean
            rms[key].append(np.sqrt(np.mean(np.sum((nom - sc.nominal) ** 2, axis=1))))
    assert np.mean(rms["auto"]) < 0.93 * np.mean(rms["4"]), rms
