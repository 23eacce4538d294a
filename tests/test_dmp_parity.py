"""Must-show 2: parity with movement_primitives (``movement_primitives.dmp.DMP``, v0.9).

``lfd.DMP.movement_primitives_compatible`` uses its formulation (``smooth_scaling`` -> "2013",
else "plain"), gains (alpha_y = 25, beta_y = 6.25, canonical alpha = -ln 0.01), basis (centres at
the phases of equally spaced times, overlap 0.8), fit (finite differences like ``numpy.gradient``
with the final velocity and acceleration zeroed, ridge least squares through a pseudo-inverse) and
its RK4 step (``step_function="rk4-cython"``, identical to its Python "rk4"), which evaluates the
forcing term one step late; lfd's ``integrator="rk4-mp"`` does the same. Its Euler step
("euler-cython") takes fixed ``int_dt`` sub-steps (plus a remainder); lfd's Euler takes
``substeps`` equal sub-steps, so the two agree when ``dt`` is a multiple of ``int_dt``.

Tolerance 1e-6 (absolute, LASA units: mm). The observed differences are 1e-13 (10 basis
functions) to 3e-8 (100, where the normal equations have condition numbers near 1e12).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import lfd
from conftest import LASA_SHAPES, lasa_demos

mp_dmp = pytest.importorskip("movement_primitives.dmp")

TOL = 1e-6


def mp_rollout(pos, dt, n_basis, smooth, start=None, goal=None, step="rk4-cython", int_dt=0.001):
    n = len(pos)
    t = np.arange(n) * dt
    d = mp_dmp.DMP(
        2, execution_time=t[-1], dt=dt, n_weights_per_dim=n_basis, smooth_scaling=smooth, int_dt=int_dt
    )
    d.imitate(t, pos)
    if start is not None:
        d.configure(start_y=start, goal_y=goal)
    _, y = d.open_loop(step_function=step)
    return d, y[:n]  # its float arange sometimes yields one sample more


@pytest.mark.parametrize("name", LASA_SHAPES[:10])
def test_open_loop_equals_movement_primitives(name):
    pos, _, dt = lasa_demos(name)[0]
    for n_basis, smooth in ((10, False), (50, True), (100, False)):
        ref, y_ref = mp_rollout(pos, dt, n_basis, smooth)
        m = lfd.DMP.movement_primitives_compatible(n_basis, smooth_scaling=smooth).fit(pos, dt)
        np.testing.assert_allclose(m.centers_, ref.forcing_term.centers, rtol=1e-14)
        np.testing.assert_allclose(m.widths_, ref.forcing_term.widths, rtol=1e-12)
        w_ref = ref.forcing_term.weights_
        assert np.abs(m.weights_ - w_ref).max() < 1e-7 * np.abs(w_ref).max()
        y, _, _ = m.rollout()
        assert y.shape == y_ref.shape
        assert np.abs(y - y_ref).max() < TOL, (name, n_basis, smooth, np.abs(y - y_ref).max())


@pytest.mark.parametrize("smooth", [False, True])
def test_new_start_and_goal_equal_movement_primitives(smooth):
    pos, _, dt = lasa_demos("Sshape")[0]
    start, goal = pos[0] + [4.0, -3.0], pos[-1] + [6.0, 8.0]
    _, y_ref = mp_rollout(pos, dt, 30, smooth, start, goal)
    m = lfd.DMP.movement_primitives_compatible(30, smooth_scaling=smooth).fit(pos, dt)
    y, _, _ = m.rollout(start=start, goal=goal)
    assert np.abs(y - y_ref).max() < TOL
    # The two forms do differ for a new goal (so the test above is not vacuous).
    other = lfd.DMP.movement_primitives_compatible(30, smooth_scaling=not smooth).fit(pos, dt)
    assert np.abs(other.rollout(start=start, goal=goal)[0] - y_ref).max() > 0.1


def mp_with(n_basis, smooth, **fields):
    """movement_primitives_compatible() with other fixed core fields, as a model file may record
    them (the integrator and sub-steps are not settings)."""
    core = json.loads(lfd._core.DmpParams.movement_primitives_compatible(n_basis, smooth).to_json())
    return lfd.DMP._from_params({**core, **fields})


def test_euler_equals_movement_primitives_euler():
    """LASA positions re-timed at dt = 4 ms, a multiple of movement_primitives' int_dt = 1 ms."""
    pos = lasa_demos("GShape")[0][0][::5]
    dt = 0.004
    start, goal = pos[0] + [3.0, -2.0], pos[-1] + [5.0, 7.0]
    for smooth in (False, True):
        _, y_ref = mp_rollout(pos, dt, 20, smooth, start, goal, step="euler-cython")
        m = mp_with(20, smooth, integrator="euler", substeps=4).fit(pos, dt)
        y, _, _ = m.rollout(start=start, goal=goal)
        assert np.abs(y - y_ref).max() < TOL


def test_rk4_mp_is_the_late_forcing_step():
    """lfd's own RK4 differs from movement_primitives' step by the one-step lag of its forcing term:
    on a 1000-sample LASA demo the difference is small but far above round-off."""
    pos, _, dt = lasa_demos("Angle")[0]
    _, y_ref = mp_rollout(pos, dt, 10, False)
    y = mp_with(10, False, integrator="rk4").fit(pos, dt).rollout()[0]
    diff = np.abs(y - y_ref).max()
    assert 1e-3 < diff < 0.5, diff
