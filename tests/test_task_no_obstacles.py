"""Demos as most recordings are: without obstacles, or with obstacles in some demos only (issue 23).

With no obstacle class the emulate tier has nothing to learn (every plan without obstacles is the
nominal path, whatever Q): no class, ``Q = I / l^2`` (l the GMR nominal's largest coordinate
range), status ``zero_gradient``, and the refinement makes the nominal the demos' pointwise mean.
References: numpy's mean of the resampled demos, the GMR nominal of ``lfd.nominal_path``, the
DMP-carried nominal of ``nominal_for``.
"""

from __future__ import annotations

import numpy as np
import pytest

import lfd
from conftest import lasa_all_shapes, lasa_demos


def _resampled(p: np.ndarray, n: int) -> np.ndarray:
    s, d = np.linspace(0, 1, len(p)), np.linspace(0, 1, n)
    return np.column_stack([np.interp(d, s, p[:, j]) for j in range(p.shape[1])])


LASA = lasa_all_shapes()


def test_the_lasa_list_is_the_30_shapes():
    assert len(LASA) == 30 and "Multi_Models_1" in LASA and "GShape" in LASA


@pytest.mark.parametrize("name", LASA)
def test_every_lasa_shape_fits_to_the_demos_mean(name):
    demos = [lfd.Demo(_resampled(p, 200)) for p, _, _ in lasa_demos(name)]
    m = lfd.TaskModel(n_threads=1).fit(demos)
    assert m.classes_ == () and m.report_["status"] == "zero_gradient"
    mean = np.mean([d.points for d in demos], axis=0)
    np.testing.assert_allclose(m.nominal_, mean, rtol=0, atol=1e-12 * np.abs(mean).max())
    # from the nominal's own start and goal the plan is the nominal itself
    np.testing.assert_array_equal(m.reproduce(), m.nominal_)
    held = demos[3].points
    path = m.reproduce(start=held[0], goal=held[-1])
    np.testing.assert_allclose(path, m.nominal_for(held[0], held[-1]), rtol=0, atol=1e-12)
    assert np.all(np.isfinite(path))


def test_q_is_one_over_the_squared_extent_and_the_paper_pipeline_is_the_gmr_nominal():
    demos = [lfd.Demo(_resampled(p, 200)) for p, _, _ in lasa_demos("Sshape")]
    m = lfd.TaskModel(refine_rounds=0, n_threads=1).fit(demos)
    mean, _ = lfd.nominal_path(demos, n_components=5)
    np.testing.assert_allclose(m.nominal_, mean, rtol=0, atol=1e-12)
    extent = np.ptp(mean, axis=0).max()
    np.testing.assert_allclose(m.reward_.Q, np.full(2, 1 / extent**2), rtol=1e-12)
    assert m.reward_.R_inv == {}


def test_scores_pr_is_nan_without_obstacles_and_reproduce_refuses_unknown_classes():
    t = np.linspace(0, 1, 80)
    demos = [lfd.Demo(np.column_stack([0.2 * t, 0.01 * np.sin(3 * t) + 1e-3 * i])) for i in range(4)]
    m = lfd.TaskModel(n_threads=1).fit(demos)
    s = m.score(demos)
    assert np.all(np.isnan(s["pr"]))
    np.testing.assert_array_equal(s["mse_r"], s["mse_av"])
    with pytest.raises(ValueError, match=r"`obstacles`.*no response to class \"marker\""):
        m.reproduce(obstacles=[lfd.Obstacle([0.1, 0.0], "marker")])
    with pytest.raises(ValueError, match="scoring='pr' is undefined"):
        lfd.model_selection.pr_scorer(m, demos)


def test_obstacles_in_some_demos_only():
    sc = lfd.paper.scenarios.corridor(seed=0)
    demos = [d if i < 4 else lfd.Demo(d.points) for i, d in enumerate(sc.train)]
    m = lfd.TaskModel(mpc=sc.mpc, max_iter=10, n_threads=1).fit(demos)
    assert m.classes_ == ("marker",)
    s = m.score(demos)
    assert np.all(np.isfinite(s["pr"][:4])) and np.all(np.isnan(s["pr"][4:]))


def test_pose_demos_without_obstacles_fit():
    t = np.linspace(0, 1, 60)
    demos = []
    for i in range(4):
        ang = 0.8 * t + 0.02 * i
        q = np.column_stack([np.cos(ang / 2), np.zeros_like(t), np.zeros_like(t), np.sin(ang / 2)])
        pts = np.column_stack([0.1 * t, 0.02 * np.sin(2 * t) + 1e-3 * i, 0.05 * t * t])
        demos.append(lfd.Demo(pts, orientations=q))
    m = lfd.TaskModel(n_threads=1).fit(demos)
    assert m.has_pose_ and m.classes_ == ()
    path, quats = m.reproduce_pose()
    np.testing.assert_array_equal(path, m.nominal_)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
