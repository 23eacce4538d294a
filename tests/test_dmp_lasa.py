"""Must-show 1: reproduction of LASA shapes by the default DMP (2013 form, 100 basis functions, ridge LS,
start compensation).

For every shape of ``LASA_SHAPES`` (14), learnt from the mean of its 7 demos and from its first demo,
a rollout to the same start and goal:

- reproduces the path with RMSE below 0.5% of the path's extent (largest per-coordinate range),
  started with the demo's own initial velocity, and from rest (several LASA demos, e.g. CShape,
  start moving; the start compensation catches up with them, see ``test_rest_start``);
- run on to three durations (``t_end = 3 tau``), ends within 0.1% of the extent of the goal with a
  speed below 0.1% of extent / tau (at ``t = tau`` it is where the demo is, and LASA demos arrive at
  the goal at up to 16 mm/s, so "at rest" can only hold once the system has settled).

The numbers per shape are printed by ``python tests/test_dmp_lasa.py`` and listed in docs/imitate.md;
``python tests/test_dmp_lasa.py --vs-mp`` prints the comparison with movement_primitives on all 30
shapes (``test_all_30_shapes_against_movement_primitives``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import lfd
from conftest import LASA_SHAPES, lasa_all_shapes, lasa_demos

RMSE_FRACTION = 0.005  # of the path's extent
END_FRACTION = 1e-3  # of the extent (position) and of extent / tau (speed), after t_end = 3 tau


def cases(name):
    demos = lasa_demos(name)
    mean = np.mean([d[0] for d in demos], axis=0)
    mean_dt = float(np.mean([d[2] for d in demos]))
    return {"mean": (mean, mean_dt), "demo0": (demos[0][0], demos[0][2])}


def measure(pos, dt, **fields):
    """(rmse/extent from rest, rmse/extent with the demo's start velocity, end error, end speed,
    end error after 3 tau, end speed after 3 tau), lengths in the data's units (mm). ``fields``:
    fixed core fields (a model file's, e.g. ``start_compensation=False``)."""
    extent = np.ptp(pos, axis=0).max()
    core = json.loads(lfd._core.DmpParams().to_json())
    m = (lfd.DMP._from_params({**core, **fields}) if fields else lfd.DMP()).fit(pos, dt)
    y0, _, _ = m.rollout()
    y, yd, _ = m.rollout(start_velocity=m.start_velocity_)
    ys, yds, _ = m.rollout(start_velocity=m.start_velocity_, t_end=3 * m.duration_)
    rmse = lambda a: float(np.sqrt(np.mean(np.sum((a - pos) ** 2, axis=1))) / extent)  # noqa: E731
    return dict(
        extent=extent,
        tau=m.duration_,
        rmse_rest=rmse(y0),
        rmse=rmse(y),
        end=float(np.linalg.norm(y[-1] - pos[-1])),
        end_speed=float(np.linalg.norm(yd[-1])),
        settled=float(np.linalg.norm(ys[-1] - pos[-1])),
        settled_speed=float(np.linalg.norm(yds[-1])),
    )


@pytest.mark.parametrize("name", LASA_SHAPES)
def test_reproduces_lasa_shape(name):
    assert len(LASA_SHAPES) >= 10
    for case, (pos, dt) in cases(name).items():
        r = measure(pos, dt)
        assert r["rmse"] < RMSE_FRACTION, (name, case, r)
        assert r["settled"] < END_FRACTION * r["extent"], (name, case, r)
        assert r["settled_speed"] < END_FRACTION * r["extent"] / r["tau"], (name, case, r)


def test_rest_start():
    """From rest, every shape is reproduced as closely as when started with the demo's own start
    velocity (the start compensation): within 0.5% of the extent and within 1.25x the RMSE with
    the start velocity plus 3e-5 of the extent (measured: at most 0.045% of the extent, WShape
    mean; the largest excess LShape demo 0, 0.0050% against 0.0026%). Without
    the compensation a shape that starts at speed (CShape demo 0 starts at 20 mm/s) lags."""
    for name in LASA_SHAPES:
        for case, (pos, dt) in cases(name).items():
            r = measure(pos, dt)
            assert r["rmse_rest"] < RMSE_FRACTION, (name, case, r)
            assert r["rmse_rest"] < 1.25 * r["rmse"] + 3e-5, (name, case, r)
    pos, dt = cases("CShape")["demo0"]
    r = measure(pos, dt, start_compensation=False)
    assert r["rmse_rest"] > 2 * RMSE_FRACTION and r["rmse"] < RMSE_FRACTION


all_shapes = lasa_all_shapes


def vs_movement_primitives(n_basis, regressions=("ls",)):
    """Per shape: (name, rmse/extent of movement_primitives' DMP with the same number of basis
    functions (its defaults, from rest), {regression: (rmse/extent of lfd's DMP from rest, with the
    learnt start velocity)}), for the mean of the 7 demos."""
    mp_dmp = pytest.importorskip("movement_primitives.dmp")
    rows = []
    for name in all_shapes():
        demos = lasa_demos(name)
        pos = np.mean([d[0] for d in demos], axis=0)
        dt = float(np.mean([d[2] for d in demos]))
        extent = np.ptp(pos, axis=0).max()
        n = len(pos)
        t = np.arange(n) * dt
        ref = mp_dmp.DMP(2, execution_time=t[-1], dt=dt, n_weights_per_dim=n_basis)
        ref.imitate(t, pos)
        y_mp = ref.open_loop()[1][:n]
        err = lambda y, pos=pos, extent=extent: float(  # noqa: E731
            np.sqrt(np.mean(np.sum((y - pos) ** 2, axis=1))) / extent
        )
        ours = {}
        for reg in regressions:
            m = lfd.DMP(n_basis, regression=reg).fit(pos, dt)
            ours[reg] = (err(m.rollout()[0]), err(m.rollout(start_velocity="learnt")[0]))
        rows.append((name, err(y_mp), ours))
    return rows


@pytest.mark.parametrize("n_basis", [50, 100])
def test_all_30_shapes_against_movement_primitives(n_basis):
    """From rest, lfd's default DMP ("ls" with the start compensation) is closer than
    movement_primitives' on every shape (issue 9's target), by 5x or more (measured: at worst
    0.125x, Multi_Models_2 with 50 basis functions; 0.069x, Worm with 100; without the
    compensation it was behind on 10 / 5 of the 30, the shapes whose demo means start fastest).
    With the learnt start velocity it is closer by 5x or more as well (8x at the least,
    Multi_Models_2 with 50)."""
    rows = vs_movement_primitives(n_basis)
    assert len(rows) == 30
    mp = np.array([r[1] for r in rows])
    ls_rest, ls_learnt = np.array([r[2]["ls"] for r in rows]).T
    ratio = ls_rest / mp
    assert ratio.max() < 0.2, [(r[0], round(q, 3)) for r, q in zip(rows, ratio)]
    # from rest as close as with the learnt start velocity, up to the compensation's span
    assert np.all(ls_rest < 3.0 * ls_learnt), [(r[0], a / b) for r, a, b in zip(rows, ls_rest, ls_learnt)]
    assert np.all(ls_learnt < 0.2 * mp), [r[0] for r, a, b in zip(rows, ls_learnt, mp) if a >= 0.2 * b]


if __name__ == "__main__":  # the per-shape tables of docs/imitate.md
    import sys

    if "--vs-mp" in sys.argv:
        # from rest: lfd's default (least squares, the start compensation) and movement_primitives;
        # lfd with the learnt start velocity
        for nb in (50, 100):
            rows = vs_movement_primitives(nb)
            print(f"n_basis={nb}: RMSE / extent, mean of the 7 demos")
            print(f"{'shape':16} {'lfd rest':>9} {'mp':>9} {'lfd learnt':>10}")
            for name, b, ours in rows:
                a, c = ours["ls"]
                mark = "" if a <= b else "  (mp closer)"
                print(f"{name:16} {100 * a:8.3f}% {100 * b:8.3f}% {100 * c:9.3f}%{mark}")
            behind = sum(ours["ls"][0] > b for _, b, ours in rows)
            print(f"lfd from rest behind movement_primitives on {behind} of {len(rows)} shapes")
            print()
        sys.exit(0)
    print(
        f"{'shape':10} {'case':5} {'extent':>7} {'RMSE rest':>10} {'RMSE v0':>8} "
        f"{'|y(T)-g|':>9} {'|yd(T)|':>8} {'|y(3T)-g|':>10} {'|yd(3T)|':>9}"
    )
    for name in LASA_SHAPES:
        for case, (pos, dt) in cases(name).items():
            r = measure(pos, dt)
            print(
                f"{name:10} {case:5} {r['extent']:7.2f} {100 * r['rmse_rest']:9.3f}% {100 * r['rmse']:7.3f}% "
                f"{r['end']:9.2e} {r['end_speed']:8.2e} {r['settled']:10.2e} {r['settled_speed']:9.2e}"
            )
