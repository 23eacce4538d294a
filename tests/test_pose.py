"""Full pose (issue 13): lfd.CartesianDMP against movement_primitives' CartesianDMP, and its invariants.

Parity: movement_primitives' ``CartesianDMP`` (v0.9) with its defaults (``dt = 0.01``,
``int_dt = 0.001``, ``n_weights_per_dim``, alpha_y = 25, beta_y = 6.25, ``execution_time = T[-1]``)
after ``imitate(T, Y)``; lfd's ``CartesianDMP.movement_primitives_compatible`` with 10 Euler
sub-steps of the orientation per 10 ms output step. Tolerance 1e-6 (positions in metres,
quaternion components).
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
from sklearn.base import clone

import lfd

mp_dmp = pytest.importorskip("movement_primitives.dmp")
pr = pytest.importorskip("pytransform3d.rotations")

TOL = 1e-6


def pose_demo(n=101, seed=0):
    """A smooth pose path from rest over [0, 1]: positions (n, 3), unit quaternions (n, 4), dt."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    b = t * t * (3 - 2 * t)
    a = rng.normal(size=3)
    pos = np.column_stack([0.3 * b + 0.05 * np.sin(np.pi * t) ** 2, -0.2 * b, 0.1 * t * t]) + a
    q0 = pr.random_quaternion(rng)
    rv = np.column_stack([1.1 * b, 0.5 * np.sin(np.pi * t) ** 2, -0.7 * b + 0.2 * t * t])
    q = np.array([pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle(r), q0) for r in rv])
    return pos, q, t[1] - t[0]


def angle(a, b):
    """Angles (rad) between rows of unit quaternions."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    w = np.sum(a * b, axis=-1)  # scalar part of conj(b) a
    v = b[..., :1] * a[..., 1:] - a[..., :1] * b[..., 1:] - np.cross(b[..., 1:], a[..., 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))  # well conditioned near 0


def mp_rollout(pos, q, dt, n_basis, smooth, start=None, goal=None):
    n = len(pos)
    t = np.arange(n) * dt
    d = mp_dmp.CartesianDMP(execution_time=t[-1], dt=dt, n_weights_per_dim=n_basis, smooth_scaling=smooth)
    d.imitate(t, np.hstack([pos, q]))
    if start is not None:
        d.configure(start_y=start, goal_y=goal)
    _, y = d.open_loop()
    return d, y[:n]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("n_basis", "smooth"), [(10, False), (25, True), (50, False)])
def test_rollout_equals_movement_primitives(seed, n_basis, smooth):
    pos, q, dt = pose_demo(seed=seed)
    ref, y_ref = mp_rollout(pos, q, dt, n_basis, smooth)
    m = lfd.CartesianDMP.movement_primitives_compatible(n_basis, smooth_scaling=smooth).fit(pos, q, dt)
    w_ref = ref.forcing_term_rot.weights_
    assert np.abs(m.orientation_weights_ - w_ref).max() < 1e-7 * np.abs(w_ref).max()
    y, qo = m.rollout()
    assert y.shape == (len(pos), 3) and qo.shape == (len(pos), 4)
    assert np.abs(y - y_ref[:, :3]).max() < TOL
    # same sign convention (both start at the demo's first sample and move continuously)
    assert np.abs(qo - y_ref[:, 3:]).max() < TOL, np.abs(qo - y_ref[:, 3:]).max()


@pytest.mark.parametrize("smooth", [False, True])
def test_new_start_and_goal_equal_movement_primitives(smooth):
    pos, q, dt = pose_demo(seed=4)
    rng = np.random.default_rng(9)
    s_q, g_q = pr.random_quaternion(rng), pr.random_quaternion(rng)
    if s_q @ q[0] < 0:
        s_q = -s_q
    start = np.hstack([pos[0] + [0.1, 0.0, -0.1], s_q])
    goal = np.hstack([pos[-1] + [0.0, 0.2, 0.1], g_q])
    _, y_ref = mp_rollout(pos, q, dt, 20, smooth, start, goal)
    m = lfd.CartesianDMP.movement_primitives_compatible(20, smooth_scaling=smooth).fit(pos, q, dt)
    y, qo = m.rollout(start[:3], goal[:3], s_q, g_q)
    assert np.abs(y - y_ref[:, :3]).max() < TOL
    assert np.abs(qo - y_ref[:, 3:]).max() < TOL
    # the two formulations differ for a new goal (so the comparison is not vacuous)
    other = lfd.CartesianDMP.movement_primitives_compatible(20, smooth_scaling=not smooth).fit(pos, q, dt)
    assert np.abs(other.rollout(start[:3], goal[:3], s_q, g_q)[1] - y_ref[:, 3:]).max() > 1e-2


def test_goal_reached_unit_norm_and_one_phase():
    pos, q, dt = pose_demo(n=201, seed=5)
    m = lfd.CartesianDMP(n_basis=30).fit(pos, q, dt)
    rng = np.random.default_rng(2)
    g_q = pr.random_quaternion(rng)
    t, y, qo = m.rollout(goal=pos[-1] + 0.1, goal_orientation=g_q, duration=3.0, return_times=True)
    assert len(t) == len(y) == len(qo) == 201 and t[-1] == 3.0
    assert angle(qo[-1], g_q) < 1e-3
    assert np.abs(np.linalg.norm(qo, axis=1) - 1.0).max() < 1e-12
    assert np.all(np.sum(qo[1:] * qo[:-1], axis=1) > 0)  # sign-continuous
    # The demonstrated start and goal reproduce the demo closely.
    y, qo = m.rollout()
    assert angle(qo, q).max() < 0.02 and np.abs(y - pos).max() < 2e-3


def test_rotating_the_demo_rotates_the_output():
    pos, q, dt = pose_demo(seed=6)
    rng = np.random.default_rng(3)
    r = pr.random_quaternion(rng)
    R = pr.matrix_from_quaternion(r)
    m = lfd.CartesianDMP(n_basis=20, formulation="plain").fit(pos, q, dt)
    y, qo = m.rollout()
    q_rot = np.array([pr.concatenate_quaternions(r, qk) for qk in q])
    m2 = lfd.CartesianDMP(n_basis=20, formulation="plain").fit(pos @ R.T, q_rot, dt)
    y2, qo2 = m2.rollout()
    want = np.array([pr.concatenate_quaternions(r, qk) for qk in qo])
    assert angle(qo2, want).max() < 1e-9
    assert np.abs(y2 - y @ R.T).max() < 1e-9


def test_estimator_contract_and_bad_input():
    pos, q, dt = pose_demo(n=50)
    m = lfd.CartesianDMP(n_basis=12, orientation_substeps=None)
    with pytest.raises(lfd.NotFittedError):
        _ = m.orientation_weights_
    c = clone(m).set_params(n_basis=8)
    assert c.get_params()["n_basis"] == 8 and m.get_params()["n_basis"] == 12
    c.fit(pos, q, dt)
    assert c.orientation_weights_.shape == (3, 8) and c.weights_.shape == (3, 8)
    # sign flips on input are removed (same model)
    flipped = q.copy()
    flipped[5::3] *= -1
    np.testing.assert_array_equal(clone(c).fit(pos, flipped, dt).orientation_weights_, c.orientation_weights_)
    bad = q.copy()
    bad[3] *= 1.1
    with pytest.raises(ValueError, match="`orientations`"):
        clone(m).fit(pos, bad, dt)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="`orientations`"):
        clone(m).fit(pos, bad, dt)
    with pytest.raises(ValueError, match="`orientations`"):
        clone(m).fit(pos, q[:, :3], dt)
    with pytest.raises(ValueError, match="`orientations`"):
        clone(m).fit(pos, q[:-1], dt)
    with pytest.raises(ValueError, match="`formulation`"):
        lfd.CartesianDMP(formulation="2002").fit(pos, q, dt)
    with pytest.raises(ValueError, match="`goal_orientation`"):
        c.rollout(goal_orientation=[1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="`goal_orientation`"):
        c.rollout(goal_orientation=[1.0, 1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="orientation_substeps"):
        lfd.CartesianDMP(orientation_substeps=0).fit(pos, q, dt)


def karcher(qs, w):
    """Weighted Karcher mean by its fixed-point iteration (pytransform3d's maps)."""
    m = qs[np.argmax(w)]
    for _ in range(200):
        r = sum(
            wi * pr.compact_axis_angle_from_quaternion(pr.concatenate_quaternions(qi, pr.q_conj(m)))
            for qi, wi in zip(qs, w)
        ) / np.sum(w)
        m = pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle(r), m)
        if np.linalg.norm(r) < 1e-15:
            break
    return m


def test_nominal_pose_one_component_is_the_closed_form():
    """One component: the nominal at t = mean time is the Karcher mean of all samples, and the
    tangent-space slope is the least-squares slope of the logs at that mean."""
    demos = []
    for seed in range(3):
        pos, q, _ = pose_demo(n=30, seed=seed)
        noise = 0.02 * np.random.default_rng(seed).normal(size=(30, 3))
        rv = noise + np.linspace(0, 1, 30)[:, None] * [0.5, -0.2, 0.1]
        q = np.array([pr.concatenate_quaternions(pr.quaternion_from_compact_axis_angle(r), q[0]) for r in rv])
        demos.append((pos, q))
    t = np.concatenate([np.linspace(0, 1, 30)] * 3)
    qs = np.concatenate([d[1] for d in demos])
    qbar = karcher(qs, np.ones(len(qs)))
    log = pr.compact_axis_angle_from_quaternion
    r = np.array([log(pr.concatenate_quaternions(qi, pr.q_conj(qbar))) for qi in qs])
    tc = t - t.mean()
    beta = tc @ r / (tc @ tc)
    m = _core_pose_fit(t, demos)
    ts = np.array([0.0, 0.3, t.mean(), 1.0])
    _, q, _, r_cov = m.regress(ts)
    exp = pr.quaternion_from_compact_axis_angle
    want = np.array([pr.concatenate_quaternions(exp(beta * (s - t.mean())), qbar) for s in ts])
    assert angle(q, want).max() < 1e-9
    assert r_cov.shape == (4, 3, 3)
    x, q2, x_cov, _ = lfd.nominal_pose(demos, n_components=1, n_steps=7, reg_covar=1e-12, tol=1e-12)
    assert x.shape == (7, 3) and q2.shape == (7, 4) and x_cov.shape == (7, 3, 3)
    assert np.abs(np.linalg.norm(q2, axis=1) - 1).max() < 1e-12


def _core_pose_fit(t, demos):
    return lfd._core.PoseGmm.fit(
        t, np.concatenate([d[0] for d in demos]), np.concatenate([d[1] for d in demos]), 1, 100, 1e-12, 1e-12
    )


def test_nominal_pose_bad_input():
    pos, q, _ = pose_demo(n=20)
    bad = q.copy()
    bad[2] = [1.0, 1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="`orientations`"):
        lfd.nominal_pose([(pos, bad)], n_components=2)
    with pytest.raises(ValueError, match="`orientations`"):
        lfd.nominal_pose([(pos, q[:, :3])], n_components=2)
    with pytest.raises(ValueError, match="demos"):
        lfd.nominal_pose([])


def test_demo_orientations_task_files_and_pickle(tmp_path):
    import pickle

    pos, q, _ = pose_demo(n=25, seed=3)
    flipped = q.copy()
    flipped[4::5] *= -1
    d = lfd.Demo(pos, [lfd.Obstacle(pos[5], "cup")], orientations=flipped)
    # sign-continuous on input: the flipped samples are flipped back
    np.testing.assert_allclose(d.orientations, q * np.sign(q[0] @ flipped[0]), atol=1e-15)
    assert lfd.Demo(pos).orientations is None
    for path in (tmp_path / "t.json", tmp_path / "t.npz"):
        lfd.io.save_demos(path, [d, lfd.Demo(pos)])
        back = lfd.io.load_demos(path)
        # read back through the unit check (renormalised: the last bit may change)
        np.testing.assert_allclose(back[0].orientations, d.orientations, rtol=0, atol=1e-15)
        assert back[1].orientations is None and back[0].obstacles == d.obstacles
    p = pickle.loads(pickle.dumps(d))
    np.testing.assert_allclose(p.orientations, d.orientations, rtol=0, atol=1e-15)
    x, qn, _, _ = lfd.nominal_pose([d, d], n_components=5, n_steps=25)
    assert angle(qn, d.orientations).max() < 0.05
    for bad, match in (
        (q[:, :3], "`orientations`"),
        (q * 1.1, "`orientations`"),
        (np.where(np.arange(4) == 1, np.nan, q), "`orientations`"),
        (q[:-1], "`orientations`"),
    ):
        with pytest.raises(ValueError, match=match):
            lfd.Demo(pos, orientations=bad)
    with pytest.raises(ValueError, match="no orientations"):
        lfd.nominal_pose([lfd.Demo(pos)])


def _pose_task_demos():
    """Three noisy 2-D demos of test_model_v1's task, with orientations turning about z."""
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, 40)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    out = []
    for i in range(3):
        rv = np.column_stack([0.1 * s, 0.0 * s, 0.8 * s * s * (3 - 2 * s)]) + 0.01 * rng.normal(size=(40, 3))
        q = np.array([pr.quaternion_from_compact_axis_angle(r) for r in rv])
        pts = base + 0.0005 * rng.normal(size=base.shape)
        out.append(lfd.Demo(pts, [lfd.Obstacle([0.06 + 0.04 * i, 0.002], "marker")], orientations=q))
    return out


def test_task_model_carries_the_orientation_in_step(tmp_path):
    demos = _pose_task_demos()
    m = lfd.TaskModel(n_components=3, exclude_radius=0.01, max_iter=3, mpc=lfd.MPC(horizon=6)).fit(demos)
    qn = m.nominal_orientations_
    assert qn.shape == (len(m.nominal_), 4)
    assert angle(qn, demos[0].orientations).max() < 0.05
    goal_q = pr.quaternion_from_compact_axis_angle([0.0, 0.0, 1.5])
    goal, obs = m.goal_ + [0.0, 0.01], [lfd.Obstacle([0.1, 0.0], "marker")]
    path, q = m.reproduce_pose(goal=goal, obstacles=obs, goal_orientation=goal_q)
    assert len(q) == len(path) and angle(q[-1], goal_q) < 1e-3
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-12
    np.testing.assert_array_equal(path, m.reproduce(goal=goal, obstacles=obs))  # positions as today
    m.save(tmp_path / "m.json")
    back = lfd.TaskModel.load(tmp_path / "m.json")
    p2, q2 = back.reproduce_pose(goal=goal, obstacles=obs, goal_orientation=goal_q)
    np.testing.assert_array_equal(p2, path)
    np.testing.assert_allclose(q2, q, rtol=0, atol=1e-15)
    # position-only models (and version 1 files) have no pose
    plain = lfd.TaskModel.load(pathlib.Path(__file__).parent / "data" / "task_model_v1.json")
    assert plain.nominal_orientations_ is None and plain.nominal_orientation_cov_ is None
    assert not plain.has_pose_
    with pytest.raises(ValueError, match="without orientations"):
        plain.reproduce_pose()
    with pytest.raises(ValueError, match="without orientations"):
        plain.reproduce_orientations()


DATA = pathlib.Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def pose_model():
    demos = _pose_task_demos()
    model = lfd.TaskModel(n_components=3, exclude_radius=0.01, max_iter=3, mpc=lfd.MPC(horizon=6))
    return demos, model.fit(demos)


def test_the_core_writes_the_pose_in_format_version_2(pose_model):
    import json

    demos, m = pose_model
    data = json.loads(m.to_json())
    assert data["version"] == 2
    assert "python" not in data  # the core's section, no Python-only one
    pose = data["pose"]
    np.testing.assert_array_equal(np.array(pose["nominal"]), m.nominal_orientations_)
    assert set(pose["qdmp"]) == {"forcing", "start", "goal"}
    # the orientation covariances are kept: (T, 3, 3), symmetric positive definite, and the
    # same as the Riemannian GMR of nominal_pose on the same demos and K
    cov = m.nominal_orientation_cov_
    assert cov.shape == (len(m.nominal_), 3, 3)
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-12, atol=0)  # to round-off
    assert np.linalg.eigvalsh(cov).min() > 0
    _, q_ref, _, r_cov = lfd.nominal_pose(demos, n_components=3, n_steps=len(m.nominal_))
    np.testing.assert_allclose(cov, r_cov, rtol=0, atol=1e-12)
    # with the refinement (the default) the nominal orientation is the demos' mean orientation:
    # each demo by slerp at the nominal's times, then their Karcher mean (pytransform3d's maps)
    t = len(m.nominal_)
    want = []
    for ti in np.linspace(0, 1, t):
        at = []
        for d in demos:
            q = np.array(d.orientations, dtype=float)
            for i in range(1, len(q)):  # sign-continuous, as the core makes them
                if q[i] @ q[i - 1] < 0:
                    q[i] = -q[i]
            u = ti * (len(q) - 1)
            k = min(int(np.floor(u)), len(q) - 2)
            at.append(pr.quaternion_slerp(q[k], q[k + 1], u - k, shortest_path=True))
        mean = karcher(at, np.ones(len(at)))
        want.append(mean if mean[0] >= 0 else -mean)
    want = np.array(want)
    want *= np.sign(np.sum(want * m.nominal_orientations_, axis=1))[:, None]
    np.testing.assert_allclose(m.nominal_orientations_, want, rtol=0, atol=1e-9)
    # the paper's pipeline (no refinement) keeps the Riemannian GMR of nominal_pose
    m0 = lfd.TaskModel(n_components=3, exclude_radius=0.01, max_iter=3, mpc=lfd.MPC(horizon=6),
                       refine_rounds=0).fit(demos)  # fmt: skip
    np.testing.assert_allclose(m0.nominal_orientations_, q_ref, rtol=0, atol=1e-12)
    # read back through the same checks, bit for bit, and written again the same
    back = lfd.TaskModel.from_json(m.to_json())
    np.testing.assert_array_equal(back.nominal_orientations_, m.nominal_orientations_)
    np.testing.assert_array_equal(back.nominal_orientation_cov_, cov)
    assert back.to_json() == m.to_json()
    # in the core alone the pose loads too
    core_only = lfd.TaskModel.from_json(json.dumps(data))
    np.testing.assert_array_equal(core_only.reproduce_orientations(), m.reproduce_orientations())


def test_version_2_without_pose_loads_and_other_versions_are_refused():
    import json

    data = json.loads((DATA / "task_model_v1.json").read_text())
    v2 = dict(data, version=2)
    m = lfd.TaskModel.from_json(json.dumps(v2))
    ref = lfd.TaskModel.from_json(json.dumps(data))
    np.testing.assert_array_equal(m.nominal_, ref.nominal_)
    assert not m.has_pose_ and json.loads(m.to_json())["version"] == 2
    for version in (0, 3, 99, "2", None):
        with pytest.raises(ValueError, match=f"version {json.dumps(version)} is not supported"):
            lfd.TaskModel.from_json(json.dumps(dict(data, version=version)))


def test_corrupted_pose_sections_are_refused(pose_model):
    import json

    _, m = pose_model
    good = json.loads(m.to_json())

    def refused(edit, match):
        d = json.loads(json.dumps(good))
        edit(d)
        with pytest.raises(ValueError, match=match):
            lfd.TaskModel.from_json(json.dumps(d))

    def set_row(d, row):
        d["pose"]["nominal"][5] = row

    refused(lambda d: set_row(d, [1.0, 1.0, 0.0, 0.0]), "not a unit quaternion")
    refused(lambda d: set_row(d, [1.0, 0.0, 0.0]), "4 values")
    refused(lambda d: d["pose"]["nominal"].pop(), "x 4")
    refused(lambda d: d["pose"]["nominal_cov"].pop(), "nominal_cov")
    refused(lambda d: d["pose"]["qdmp"].pop("goal"), "goal")
    refused(lambda d: d.update(version=1), "needs format version 2")


def test_a_version_1_file_with_the_python_sections_pose_loads_and_plans_as_written():
    """Files of the lfd before format version 2 kept the pose in the Python-only section.

    tests/data/task_model_v1_pose.json was written by that lfd (the commit before format version 2)
    with ``TaskModel(n_components=3, exclude_radius=0.01, max_iter=3, mpc=MPC(horizon=6))`` fitted on
    ``_pose_task_demos()``, the npz holding its ``reproduce_pose`` for the goal, obstacle and goal
    orientation stored there.
    """
    import json

    data = json.loads((DATA / "task_model_v1_pose.json").read_text())
    assert data["version"] == 1 and "pose" in data["python"] and "pose" not in data
    ref = np.load(DATA / "task_model_v1_pose_reproduce.npz")
    m = lfd.TaskModel.load(DATA / "task_model_v1_pose.json")
    assert m.has_pose_ and m.nominal_orientation_cov_ is None  # that lfd did not keep it
    np.testing.assert_array_equal(m.nominal_orientations_, ref["nominal_orientations"])
    path, q = m.reproduce_pose(
        goal=ref["goal"], obstacles=[lfd.Obstacle(ref["obstacle"], "marker")],
        goal_orientation=ref["goal_orientation"],
    )  # fmt: skip
    np.testing.assert_array_equal(path, ref["path"])
    np.testing.assert_allclose(q, ref["orientations"], rtol=0, atol=1e-15)
    # saved again, it is a version 2 file with the pose in the core's section
    again = json.loads(m.to_json())
    assert again["version"] == 2 and "pose" in again and "python" not in again
    back = lfd.TaskModel.from_json(m.to_json())
    np.testing.assert_array_equal(back.reproduce_orientations(), m.reproduce_orientations())
    # a corrupted old-style pose is refused
    data["python"]["pose"]["nominal"] = data["python"]["pose"]["nominal"][:-1]
    with pytest.raises(ValueError, match="pose"):
        lfd.TaskModel.from_json(json.dumps(data))


def test_demos_of_which_only_some_have_orientations_learn_positions_only():
    demos = _pose_task_demos()
    mixed = [demos[0], lfd.Demo(demos[1].points, demos[1].obstacles), demos[2]]
    model = lfd.TaskModel(n_components=3, exclude_radius=0.01, max_iter=2, mpc=lfd.MPC(horizon=6))
    with pytest.warns(lfd.LfdWarning, match="only 2 of 3 demos have orientations"):
        model.fit(mixed)
    assert not model.has_pose_ and model.nominal_orientations_ is None
    positions_only = [lfd.Demo(d.points, d.obstacles) for d in demos]
    plain = lfd.TaskModel(**model.get_params(deep=False)).fit(positions_only)
    np.testing.assert_array_equal(model.nominal_, plain.nominal_)


def test_reproduce_orientations_in_a_duration(pose_model):
    _, m = pose_model
    goal_q = pr.quaternion_from_compact_axis_angle([0.2, 0.0, 1.2])
    q = m.reproduce_orientations(goal_orientation=goal_q)
    rot = m.reproduce_orientations(goal_orientation=goal_q, duration=4.0)
    assert isinstance(rot, lfd.OrientationTrajectory)
    np.testing.assert_array_equal(rot.q, q)  # the same samples, as the positions of reproduce
    np.testing.assert_array_equal(rot.t, m.reproduce(duration=4.0).t)
    # omega is the unit-duration rollout's over 4 s (its rate check is the core's test)
    unit = m.reproduce_orientations(goal_orientation=goal_q, duration=1.0)
    np.testing.assert_allclose(rot.omega * 4.0, unit.omega, rtol=1e-15, atol=1e-18)
    assert np.abs(unit.omega).max() > 0.1
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="duration"):
            m.reproduce_orientations(duration=bad)
