"""lfd.OnlinePlanner and TaskModel.online (issue 12): ticking through a path around obstacles
that stand still gives lfd.plan's path; bad input names the argument; replanning every tick
keeps the learnt clearance around a moving marker where a plan made once does not."""

import numpy as np
import pytest

import lfd
import lfd.paper.scenarios as scenarios


def _curved(T=120):
    x = np.linspace(0.0, 0.2, T)
    return np.column_stack([x, 0.01 * np.sin(10 * x)])


def _reward():
    return lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8, 8576.3], "cup": [2500, 3500]})


def _run(op, obstacles, classes=None):
    path = [op.position]
    while not op.done:
        path.append(op.step(obstacles, classes=classes))
    return np.array(path)


@pytest.mark.parametrize(
    "mpc",
    [lfd.MPC(), lfd.MPC(horizon=20, d_bounds=(-0.004, 0.02), u_max=0.01), lfd.MPC(A=[[0.3]], B=[[0.9]])],
)
def test_static_obstacles_give_the_plan(mpc):
    nom, rw = _curved(), _reward()
    obs = [lfd.Obstacle([0.06, 0.012], "marker"), lfd.Obstacle([0.13, -0.004], "cup")]
    ref = lfd.plan(nom, obs, rw, mpc).path
    op = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=0.01)
    pos = np.array([o.position for o in obs])
    path = _run(op, pos, ["marker", "cup"])
    np.testing.assert_allclose(path, ref, rtol=0, atol=1e-9)
    # once done a tick holds at the goal; reset starts afresh and gives the same path again
    np.testing.assert_array_equal(op.step(pos, classes=["marker", "cup"]), ref[-1])
    op.reset()
    assert op.sample == 0 and op.phase == 0.0 and not op.done
    np.testing.assert_array_equal(_run(op, pos, ["marker", "cup"]), path)


@pytest.fixture(scope="module")
def corridor_model():
    sc = scenarios.corridor(seed=0, n_train=4, n_test=1)
    return sc, lfd.TaskModel(mpc=sc.mpc, max_iter=3).fit(sc.train)


def test_task_model_online_static_is_reproduce(corridor_model):
    sc, model = corridor_model
    start, goal = sc.start + [0.0, 0.002], sc.goal + [0.005, -0.003]
    marker = [0.13, 0.008]
    ref = model.reproduce(start, goal, [lfd.Obstacle(marker, "marker")])
    op = model.online(start, goal)
    assert op.n_samples == ref.shape[0]
    # the default limits (the demos' peaks x 1.5) do not bind along the path: the same path; the
    # path ends moving, faster than the limits stop in one tick, so the command brakes past the
    # goal and returns to it in a few more ticks
    got = _run(op, np.array([marker]))
    np.testing.assert_allclose(got[: ref.shape[0]], ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got[-1], ref[-1])
    assert op.ticks == got.shape[0] - 1 <= ref.shape[0] + 5
    # a 1 kHz control period over 2 s: 2001 samples, along the same carried nominal
    fast = model.online(start, goal, duration=2.0, dt=0.001)
    assert fast.n_samples == 2001
    free = _run(fast, np.empty((0, 2)))
    nom = model.nominal_for(start, goal)
    np.testing.assert_allclose(free[0], nom[0], atol=1e-12)
    np.testing.assert_allclose(free[-1], nom[-1], atol=1e-12)
    with pytest.raises(ValueError, match="dt"):
        model.online(start, goal, duration=1.0, dt=-0.1)
    with pytest.raises(ValueError, match="duration"):
        model.online(start, goal, duration=0.0)


def test_bad_input_names_the_argument():
    nom, rw = _curved(40), _reward()
    with pytest.raises(ValueError, match="dt"):
        lfd.OnlinePlanner(nom, rw, dt=0.0)
    with pytest.raises(ValueError, match="max_obstacles"):
        lfd.OnlinePlanner(nom, rw, max_obstacles=-1)
    with pytest.raises(ValueError, match="phase_gain"):
        lfd.OnlinePlanner(nom, rw, phase_gain=-1.0)
    with pytest.raises(ValueError, match="nominal"):
        lfd.OnlinePlanner(nom[:, :1], rw)
    with pytest.raises(TypeError, match="reward"):
        lfd.OnlinePlanner(nom, None)
    op = lfd.OnlinePlanner(nom, rw, max_obstacles=2, dt=0.01)
    good = np.array([[0.1, 0.01]])
    cases = [
        ("obstacles", dict(obstacles=np.zeros((1, 3)))),
        ("obstacles", dict(obstacles=np.zeros(2))),
        ("obstacles", dict(obstacles=np.zeros((3, 2)))),
        ("obstacles", dict(obstacles=np.array([[np.nan, 0.0]]))),
        ("velocities", dict(obstacles=good, velocities=np.zeros((2, 2)))),
        ("velocities", dict(obstacles=good, velocities=np.array([[0.0, np.inf]]))),
        ("actual", dict(obstacles=good, actual=np.zeros(3))),
        ("actual", dict(obstacles=good, actual=np.array([0.0, np.nan]))),
        ("classes", dict(obstacles=good, classes=["bucket"])),
        ("classes", dict(obstacles=good, classes=["marker", "cup"])),
    ]
    for name, kw in cases:
        with pytest.raises(ValueError, match=name):
            op.step(**kw)
    with pytest.raises(TypeError, match="obstacles"):
        op.step([[0.1, 0.01]])
    with pytest.raises(TypeError, match="velocities"):
        op.step(good, velocities=np.zeros((1, 2), dtype=np.float32))
    # nothing moved
    assert op.sample == 0 and op.phase == 0.0
    op.step(good)
    assert op.sample == 1


def test_phase_stopping_holds_the_command_when_the_actor_lags():
    nom, rw = _curved(50), _reward()
    op = lfd.OnlinePlanner(nom, rw, dt=0.01, phase_gain=1e4)
    start = nom[0].copy()
    held = 0
    for _ in range(30):
        cmd = op.position
        before = op.phase
        x = op.step(np.empty((0, 2)), actual=start)
        e2 = float(np.sum((start - cmd) ** 2))
        assert op.phase == pytest.approx(before + 1.0 / (1.0 + 1e4 * e2), abs=1e-12)
        if op.sample == int(before):
            held += 1
            np.testing.assert_array_equal(x, cmd)
    assert 0 < held < 30


def _clearance(path, marker_at, dt):
    return min(np.linalg.norm(x - marker_at(i * dt)) for i, x in enumerate(path))


def test_replanning_keeps_the_learnt_clearance_around_a_moving_marker():
    """The corridor's true reward and walls; a marker on a conveyor crosses the path at
    x = 13 cm, upwards at 6 cm/s, when the actor passes there. Planned once around its
    position at t = 0 (5.5 cm below the path) the path runs through it; replanned every tick
    with its position and velocity, the actor keeps 80 % of the clearance it keeps from a
    marker standing at the crossing."""
    sc = scenarios.corridor(seed=0, n_train=1, n_test=1, noise=0.0)
    nom, rw, mpc = sc.nominal, sc.reward, sc.mpc
    T = nom.shape[0]
    duration = 2.0
    dt = duration / (T - 1)
    i_cross = int(np.argmin(np.abs(nom[:, 0] - 0.13)))
    v = np.array([0.0, 0.06])
    crossing = nom[i_cross] + [0.0, 0.001]
    o0 = crossing - v * i_cross * dt

    def marker_at(t):
        return o0 + v * t

    static = lfd.plan(nom, [lfd.Obstacle(crossing, "marker")], rw, mpc).path
    learnt = min(np.linalg.norm(static - crossing, axis=1))
    assert learnt > 0.01
    once = lfd.plan(nom, [lfd.Obstacle(o0, "marker")], rw, mpc).path
    op = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=1, dt=dt)
    path = [op.position]
    while not op.done:
        path.append(op.step(marker_at(op.sample * dt)[None, :], velocities=v[None, :]))
    online = np.array(path)
    c_once, c_online = _clearance(once, marker_at, dt), _clearance(online, marker_at, dt)
    assert c_once < 0.2 * learnt, (c_once, learnt)
    assert c_online >= 0.8 * learnt, (c_online, learnt)
    # the walls hold while dodging
    normals = lfd.path_normals(nom)[:, :, 0]
    offsets = np.einsum("tp,tp->t", online - nom, normals)
    assert np.all(np.abs(offsets) <= 0.02 + 1e-12)


def test_conveyor_scenario_demos_keep_clearance_where_plan_once_does_not():
    sc = scenarios.conveyor(0, n_train=2, n_test=2)
    assert len(sc.train) == 2 and len(sc.test) == 2
    # the static training demos are the corridor's
    static = scenarios.corridor(0, n_train=2, n_test=1)
    np.testing.assert_array_equal(sc.train[0].points, static.train[0].points)
    for k, clean in enumerate(sc.test_paths):
        marker_at = [sc.positions(k, i) for i in range(len(clean))]
        c_online = min(np.min(np.linalg.norm(clean[i] - marker_at[i], axis=1)) for i in range(len(clean)))
        once = lfd.plan(sc.nominal, list(sc.test[k].obstacles), sc.reward, sc.mpc).path
        c_once = min(np.min(np.linalg.norm(once[i] - marker_at[i], axis=1)) for i in range(len(once)))
        assert c_online > 0.01 > 0.005 > c_once, (c_online, c_once)
        # the demo is the online path plus noise of the corridor's size
        rms = np.sqrt(np.mean(np.sum((sc.test[k].points - clean) ** 2, axis=1)))
        assert 0.0005 < rms < 0.005


def test_cli_simulate_writes_the_online_path_and_a_gif(corridor_model, tmp_path, capsys):
    from lfd import cli

    sc, model = corridor_model
    path = tmp_path / "model.json"
    model.save(path)
    csv = tmp_path / "run.csv"
    args = [str(path), "--obstacle", "marker:0.13,-0.06", "--velocity", "0,0.05", "--duration", "2"]
    assert cli.main(["simulate", *args, "-o", str(csv)]) == 0
    got = np.loadtxt(csv, delimiter=",", skiprows=1)
    # the same run through the API
    op = model.online(duration=2.0)
    dt = 2.0 / (op.n_samples - 1)
    p0, v = np.array([[0.13, -0.06]]), np.array([[0.0, 0.05]])
    ref = [op.position]
    while not op.done:
        ref.append(op.step(p0 + v * (op.ticks * dt), v, classes=["marker"]))
    np.testing.assert_allclose(got[:, 1:], np.array(ref), rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[:, 0], np.arange(len(ref)) * dt, rtol=1e-12)
    assert "smallest distance" in capsys.readouterr().out
    # more velocities than obstacles: an error naming --velocity
    assert cli.main(["simulate", *args, "--velocity", "0,0", "-o", str(csv)]) == 1
    assert "--velocity" in capsys.readouterr().err
    pytest.importorskip("matplotlib")
    from PIL import Image

    gif = tmp_path / "run.gif"
    assert cli.main(["simulate", *args, "--duration", "0.5", "-o", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 5


def test_a_predicted_trajectory_is_the_prediction_it_holds():
    # The constant-velocity prediction given as a trajectory (K = the horizon) gives the
    # velocities' path within 1e-12; a trajectory of the positions now (K = 1) is standing
    # still; bad trajectories name the argument.
    nom, rw, dt = _curved(150), _reward(), 0.01
    mpc = lfd.MPC(horizon=12)
    o0, v = np.array([[0.1, -0.05], [0.15, 0.04]]), np.array([[0.0, 0.05], [0.02, -0.03]])
    a = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=dt)
    b = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=dt)
    c = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=dt)
    d = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=dt)
    k = np.arange(1, 13)[:, None, None]
    tick = 0
    while not a.done:
        pos = o0 + v * tick * dt
        traj = pos[None] + k * (dt * v)[None]
        ya, yb = a.step(pos, velocities=v), b.step(pos, trajectory=traj)
        np.testing.assert_allclose(ya, yb, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(c.step(pos), d.step(pos, trajectory=pos[None]))
        tick += 1
    op = lfd.OnlinePlanner(nom, rw, mpc, max_obstacles=2, dt=dt)
    for bad in (np.zeros((3, 2)), np.zeros((0, 2, 2)), np.full((2, 2, 2), np.nan)):
        with pytest.raises(ValueError, match="trajectory"):
            op.step(o0, trajectory=bad)
    with pytest.raises(ValueError, match="trajectory"):
        op.step(o0, velocities=v, trajectory=o0[None])
    with pytest.raises(TypeError, match="trajectory"):
        op.step(o0, trajectory=[[[0.1, 0.0]]])
    assert op.sample == 0
