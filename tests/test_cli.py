"""The ``lfd`` command line, run as a subprocess: every command, bad files and bad arguments."""

from __future__ import annotations

import json
import os
import pathlib
import shlex
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import lfd
from conftest import sigint_default
from lfd import io
from lfd.paper import experiments, scenarios

ENV = dict(os.environ, PYTHONUNBUFFERED="1", RAYON_NUM_THREADS=os.environ.get("RAYON_NUM_THREADS", "2"))


def _lfd_command() -> list:
    exe = pathlib.Path(sys.executable).parent / ("lfd.exe" if os.name == "nt" else "lfd")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("lfd")
    return [found] if found else [sys.executable, "-m", "lfd.cli"]


LFD = _lfd_command()


def run(*args, cwd=None, timeout=120, prefix=None):
    cmd = (prefix or LFD) + [str(a) for a in args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout, env=ENV)


def assert_one_line_error(res, *needles, code=None):
    assert res.returncode != 0, res.stdout
    if code is not None:
        assert res.returncode == code, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("lfd: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# --------------------------------------------------------------------------------------------------
# fixtures: a task file from the corridor scenario, and a model fitted by `lfd fit`


@pytest.fixture(scope="module")
def scenario():
    return scenarios.corridor(0)


@pytest.fixture(scope="module")
def files(tmp_path_factory, scenario):
    d = tmp_path_factory.mktemp("cli")
    io.save_demos(d / "demos.json", scenario.train)
    io.save_demos(d / "demos.npz", scenario.train)
    return d


@pytest.fixture(scope="module")
def fitted(files):
    res = run(
        "fit", files / "demos.json", "-o", files / "model.json", "--exclude-radius", "0.03", "--walls", "0.02"
    )
    assert res.returncode == 0, res.stderr
    return res


def test_entry_point_is_installed():
    assert pathlib.Path(LFD[0]).name.startswith("lfd") or LFD[1:] == ["-m", "lfd.cli"]
    res = run("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"lfd {lfd.__version__}"


COMMANDS = ("demo", "fit", "reproduce", "plot", "simulate", "tune")


def test_help_and_bare_lfd_list_every_command_with_one_line():
    from lfd import cli

    for res in (run("--help"), run()):  # bare lfd prints the help on stdout and exits 0
        assert res.returncode == 0 and res.stderr == "", res.stderr
        lines = res.stdout.splitlines()
        for c in COMMANDS:
            line = next(ln for ln in lines if ln.split()[:1] == [c])
            assert line.split(None, 1)[1] == cli._COMMANDS[c][1], line  # its one-line description
    assert run().stdout == run("--help").stdout


# --------------------------------------------------------------------------------------------------
# lfd demo


def test_demo_prints_the_results_and_writes_the_figure(tmp_path):
    res = run("demo", cwd=tmp_path)  # corridor by default, the figure in the current folder
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for needle in (
        "lengths in m",
        "MSE_R [m^2]",
        "MSE_av [m^2]",
        "test MSE_R [m^2]",
        "train MSE_R [m^2]",
        "Pr [%]",
        "training",
        "test",
        "theta",
        "truth",
        "Q_x",
        "R_inv[marker]_y",
        "fit:",
        "lfd (GMR + DMP + IOC/MPC)",
        "figure:",
    ):
        assert needle in out, needle
    png = (tmp_path / "lfd-demo-corridor.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) < 400_000
    # the learnt theta is printed beside the truth the demos were made with
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines() if ln.startswith(("Q_", "R_inv"))}
    assert float(rows["Q_x"][1]) == 200.0 and float(rows["R_inv[marker]_y"][1]) == 8576.3
    assert "iteration" in res.stderr  # the progress bar


def test_demo_without_matplotlib_skips_the_figure(tmp_path):
    code = "import sys; sys.modules['matplotlib'] = None; from lfd.cli import main; sys.exit(main())"
    res = run("demo", "sweep", "--quiet", cwd=tmp_path, prefix=[sys.executable, "-c", code])
    assert res.returncode == 0, res.stderr
    assert "R_inv[cup]_x" in res.stdout and "matplotlib" not in res.stdout
    assert res.stderr.splitlines() == ["lfd: warning: the figure needs matplotlib: pip install 'lfd[plot]'; "
                                       "no figure written"], res.stderr  # fmt: skip
    assert not list(tmp_path.iterdir())


def test_demo_bad_arguments(tmp_path):
    assert_one_line_error(run("demo", "kitchen"), "invalid choice", "kitchen", code=2)
    assert_one_line_error(run("demo", "--seed", "x"), "--seed", code=2)
    res = run("demo", "--quiet", "--figure", tmp_path / "no" / "demo.png")
    assert_one_line_error(res, "demo.png", "does not exist", code=1)


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_bar_on_a_terminal_and_in_a_log():
    from lfd.cli import _Progress

    term = _Stream(True)
    bar = _Progress(10, stream=term)
    for i, loss in ((1, 0.5), (2, 0.25), (5, 0.125)):
        assert bar(i, loss) is None  # never stops the fit
    bar.close()
    frames = term.text.split("\r")[1:]
    assert len(frames) == 3 and term.text.endswith("\n")
    assert "[############............] iteration 5/10  loss 0.125" in frames[-1]
    log = _Stream(False)
    bar = _Progress(None, stream=log)
    bar(1, 0.5)
    bar(2, 0.25)
    bar.close()
    lines = log.text.splitlines()
    assert [ln.split("  ")[:2] for ln in lines] == [
        ["fit iteration 1", "loss 0.5"],
        ["fit iteration 2", "loss 0.25"],
    ]
    assert "\r" not in log.text
    quiet = _Stream(True)
    bar = _Progress(10, stream=quiet, enabled=False)
    bar(1, 0.5)
    bar.close()
    assert quiet.text == "" and bar.iteration == 1 and bar.loss == 0.5


# --------------------------------------------------------------------------------------------------
# lfd fit


def test_fit_writes_a_loadable_model(files, fitted, scenario):
    model = lfd.TaskModel.load(files / "model.json")
    assert model.classes_ == ("marker",)
    assert "model written to" in fitted.stdout and "R_inv[marker]_x" in fitted.stdout
    assert "iteration" in fitted.stderr and "loss" in fitted.stderr
    # the same as fitting in Python with the same settings
    ref = lfd.TaskModel(exclude_radius=0.03, mpc=lfd.MPC(d_bounds=(-0.02, 0.02))).fit(list(scenario.train))
    np.testing.assert_array_equal(model.reward_.theta, ref.reward_.theta)
    np.testing.assert_array_equal(model.nominal_, ref.nominal_)


def test_fit_from_npz_gives_the_same_model(files, fitted):
    res = run(
        "fit",
        files / "demos.npz",
        "-o",
        files / "model_npz.json",
        "--exclude-radius",
        "0.03",
        "--walls",
        "0.02",
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert "iteration" not in res.stderr
    a = lfd.TaskModel.load(files / "model.json")
    b = lfd.TaskModel.load(files / "model_npz.json")
    np.testing.assert_array_equal(a.reward_.theta, b.reward_.theta)


def test_fit_bad_files(tmp_path, scenario):
    assert_one_line_error(run("fit", tmp_path / "nope.json", "-o", tmp_path / "m.json"), "nope.json", code=1)
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "lfd-demos", "version": 1, "demos": [')
    assert_one_line_error(run("fit", bad, "-o", tmp_path / "m.json"), "not valid JSON", code=1)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hello": 1}))
    assert_one_line_error(run("fit", other, "-o", tmp_path / "m.json"), "not an lfd task file", code=1)
    shapes = tmp_path / "shapes.json"
    shapes.write_text(
        json.dumps({"format": "lfd-demos", "version": 1, "demos": [{"points": [1.0, 2.0, 3.0]}]})
    )
    assert_one_line_error(run("fit", shapes, "-o", tmp_path / "m.json"), "demo 0", "points", code=1)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 this is not a zip archive")
    assert_one_line_error(run("fit", junk, "-o", tmp_path / "m.json"), "junk.npz", code=1)
    io.save_demos(tmp_path / "d.json", scenario.train[:3])
    assert_one_line_error(run("fit", tmp_path / "d.json", "-o", tmp_path / "no" / "m.json"), "does not exist")
    assert not (tmp_path / "m.json").exists()


def test_fit_bad_arguments(tmp_path, files):
    assert_one_line_error(run("fit", files / "demos.json"), "-o", code=2)
    assert_one_line_error(
        run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--components", "x"),
        "--components",
        code=2,
    )
    assert_one_line_error(
        run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--components", "0"),
        "n_components",
        code=1,
    )
    assert_one_line_error(
        run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--frobnicate"), "--frobnicate", code=2
    )
    assert_one_line_error(
        run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--walls", "-0.01"), "--walls", code=2
    )
    assert_one_line_error(
        run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--lag", "1.5"), "lag", code=1
    )
    assert_one_line_error(run("fit"), "DEMOS", code=2)
    res = run("fit", files / "demos.json", "-o", tmp_path / "m.json", "--walls", "0.02", "--d-bounds", "-1,1")
    assert_one_line_error(res, "--d-bounds", "not allowed with argument --walls", code=2)
    assert_one_line_error(run("bake"), "bake", code=2)


def test_ctrl_c_stops_a_fit_cleanly(tmp_path, files):
    out = tmp_path / "m.json"
    proc = subprocess.Popen(
        LFD + ["fit", str(files / "demos.json"), "-o", str(out), "--starts", "16", "--max-iter", "1000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        preexec_fn=sigint_default,
    )
    seen = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if "iteration" in line:
            break
    assert seen and "iteration" in seen[-1], "".join(seen)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, stderr)
    assert "Traceback" not in stderr
    last = [ln for ln in stderr.splitlines() if ln.strip()][-1]
    assert last.startswith("lfd: interrupted: the fit was stopped at IOC iteration") and "no model" in last
    assert not out.exists()


# --------------------------------------------------------------------------------------------------
# lfd reproduce


def test_reproduce_writes_the_models_path(tmp_path, files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    obstacle = lfd.Obstacle([0.12, -0.008], "marker")
    res = run(
        "reproduce",
        files / "model.json",
        "--start",
        "0.002,-0.001",
        "--goal",
        "0.255,0.004",
        "--obstacle",
        "marker:0.12,-0.008",
        "-o",
        tmp_path / "path.csv",
        "--plot",
        tmp_path / "p.png",
    )
    assert res.returncode == 0, res.stderr
    got = np.loadtxt(tmp_path / "path.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "path.csv").read_text().splitlines()[0] == "x,y"
    want = model.reproduce(start=[0.002, -0.001], goal=[0.255, 0.004], obstacles=[obstacle])
    np.testing.assert_array_equal(got, want)  # %.17g round-trips exactly
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_reproduce_to_stdout_with_negative_coordinates(files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    res = run("reproduce", files / "model.json", "--obstacle", "marker:0.1,-0.01", "--start", "-0.001,0.0")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0] == "x,y"
    got = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    want = model.reproduce(start=[-0.001, 0.0], obstacles=[lfd.Obstacle([0.1, -0.01], "marker")])
    np.testing.assert_array_equal(got, want)


def test_reproduce_bad_input(tmp_path, files, fitted):
    m = files / "model.json"
    assert_one_line_error(run("reproduce", tmp_path / "none.json"), "none.json", code=1)
    assert_one_line_error(run("reproduce", m, "--obstacle", "cup:0.1,0.0"), "cup", code=1)
    assert_one_line_error(run("reproduce", m, "--start", "a,b"), "--start", code=1)
    assert_one_line_error(run("reproduce", m, "--goal", "0.1,0.2,0.3"), "--goal", "2-D", code=1)
    assert_one_line_error(run("reproduce", m, "--obstacle", "0.1,0.2"), "CLASS:X,Y", code=1)
    assert_one_line_error(run("reproduce", m, "--start"), "--start", code=2)
    broken = tmp_path / "broken.json"
    broken.write_text(m.read_text()[:200])
    assert_one_line_error(run("reproduce", broken), "broken.json", "not valid JSON", code=1)
    future = tmp_path / "future.json"
    data = json.loads(m.read_text())
    data["version"] = 99
    future.write_text(json.dumps(data))
    assert_one_line_error(run("reproduce", future), "99", code=1)


def test_reproduce_plot_without_matplotlib(tmp_path, files, fitted):
    code = "import sys; sys.modules['matplotlib'] = None; from lfd.cli import main; sys.exit(main())"
    res = run(
        "reproduce",
        files / "model.json",
        "-o",
        tmp_path / "p.csv",
        "--plot",
        tmp_path / "p.png",
        prefix=[sys.executable, "-c", code],
    )
    assert_one_line_error(res, "matplotlib", code=1)
    assert not (tmp_path / "p.csv").exists()


# --------------------------------------------------------------------------------------------------
# lfd plot


def test_plot_writes_a_figure(tmp_path, files, fitted):
    res = run("plot", files / "model.json", "-o", tmp_path / "model.png", "--demos", files / "demos.json")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "model.png").read_bytes()[:4] == b"\x89PNG"
    shutil.copy(files / "model.json", tmp_path / "m.json")
    res = run("plot", tmp_path / "m.json", "--obstacle", "marker:0.1,0.005")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "m.png").exists()


def test_plot_bad_input(tmp_path, files, fitted):
    assert_one_line_error(run("plot", tmp_path / "none.json"), "none.json", code=1)
    assert_one_line_error(run("plot", files / "demos.json"), "demos.json", "not an lfd task model", code=1)
    assert_one_line_error(
        run("plot", files / "model.json", "-o", tmp_path / "no" / "f.png"), "does not exist"
    )
    assert_one_line_error(run("plot"), "MODEL", code=2)


# --------------------------------------------------------------------------------------------------
# issue 9: timed trajectories, warnings, auto components, 3-D, quiet logs


def test_progress_bar_in_a_log_writes_a_few_lines_only():
    from lfd.cli import _Progress

    log = _Stream(False)
    bar = _Progress(None, stream=log)
    for i in range(1, 72):  # lfd demo's 71 iterations
        bar(i, 1.0 / i)
    bar.close()
    lines = log.text.splitlines()
    assert [ln.split("  ")[0] for ln in lines] == ["fit iteration 1", "fit iteration 10", "fit iteration 71"]
    log = _Stream(False)
    bar = _Progress(100, stream=log)
    for i in range(1, 101):
        bar(i, 1.0)
    bar.close()
    counts = [ln.split("iteration ")[1].split("  ")[0] for ln in log.text.splitlines()]
    assert counts == ["1/100", "25/100", "50/100", "75/100", "100/100"]


def test_reproduce_with_a_duration_writes_times_and_velocities(tmp_path, files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    m = files / "model.json"
    res = run("reproduce", m, "--goal", "0.255,0.004", "--duration", "2.5", "-o", tmp_path / "t.csv")
    assert res.returncode == 0, res.stderr
    assert "over 2.5 s" in res.stdout
    text = (tmp_path / "t.csv").read_text().splitlines()
    assert text[0] == "t,x,y,xd,yd,xdd,ydd"
    got = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    want = model.reproduce(goal=[0.255, 0.004], duration=2.5)
    np.testing.assert_array_equal(got, np.column_stack([want.t, want.x, want.xd, want.xdd]))
    assert_one_line_error(run("reproduce", files / "model.json", "--duration", "0"), "--duration", code=2)
    assert_one_line_error(run("reproduce", files / "model.json", "--duration", "soon"), "--duration", code=2)


def test_reproduce_prints_warnings_on_one_line(files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    far = model.goal_ + np.array([0.0, 0.2])
    res = run("reproduce", files / "model.json", "--goal", ",".join(repr(float(v)) for v in far))
    assert res.returncode == 0, res.stderr
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("lfd: warning: goal")]
    assert len(warn) == 1 and "beyond what they cover" in warn[0], res.stderr
    assert "Warning" not in res.stderr  # no Python warning lines


def _demos_3d(n=5, seed=0):
    """3-D demos of different lengths detouring around a marker in the x-y plane only."""
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n):
        T = 60 + 10 * i
        s = np.linspace(0, 1, T)
        base = np.column_stack([0.3 * s, 0.05 * np.sin(np.pi * s), 0.1 * s * (1 - s) + 0.02 * s])
        marker = base[T // 2] + np.array([0.0, 0.012 * (-1) ** i, 0.0])
        pts = base.copy()
        pts[:, 1] -= (-1) ** i * 0.01 * np.exp(-(((s - 0.5) / 0.08) ** 2))
        demos.append(lfd.Demo(pts + 0.0005 * rng.normal(size=pts.shape), [lfd.Obstacle(marker, "marker")]))
    return demos


def test_three_dimensional_fit_reproduce_and_plot(tmp_path):
    pytest.importorskip("matplotlib")
    io.save_demos(tmp_path / "d3.json", _demos_3d())
    m3 = tmp_path / "m3.json"
    res = run(
        "fit", tmp_path / "d3.json", "-o", m3, "--max-iter", "5", "--components", "auto",
        "--exclude-radius", "0.01", "--soft-exclusion",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "components: " in res.stdout
    model = lfd.TaskModel.load(tmp_path / "m3.json")
    assert model.soft_exclusion and model.exclude_radius == 0.01
    assert model.n_components == "auto" and model.n_components_ == min(model.bic_, key=model.bic_.get)
    res = run(
        "reproduce", tmp_path / "m3.json", "--obstacle", "marker:0.15,0.06,0.03", "--duration", "1",
        "-o", tmp_path / "p3.csv", "--plot", tmp_path / "r3.png",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "p3.csv").read_text().splitlines()[0] == "t,x,y,z,xd,yd,zd,xdd,ydd,zdd"
    assert (tmp_path / "r3.png").read_bytes()[:4] == b"\x89PNG"
    res = run("plot", tmp_path / "m3.json", "--demos", tmp_path / "d3.json", "-o", tmp_path / "m3.png")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "m3.png").read_bytes()[:4] == b"\x89PNG"


def test_tables_never_print_minus_zero():
    from types import SimpleNamespace

    from lfd.paper import experiments

    assert experiments._f1(-0.04, 6) == "   0.0" and experiments._f1(-0.06, 6) == "  -0.1"
    rows = [{"method": "DMP", "mse_r": 1.0, "pr": -1e-13, "train_mse_r": 1.0, "note": ""}]
    exp = SimpleNamespace(name="sweep", scenario=SimpleNamespace(test=[None]), baselines=rows, notes=[])
    text = experiments.format_baselines(exp)
    assert "-0.0" not in text and " 0.0 " in text


def test_figures_colour_each_cases_obstacles_and_list_the_goal():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Circle

    from lfd import plot

    s = np.linspace(0, 1, 30)
    path = np.column_stack([s, 0.1 * s])
    cases = [
        (path, path, path[-1], [lfd.Obstacle([0.5, 0.06], "marker")]),
        (path + [0, 0.02], path, path[-1] + [0, 0.02], [lfd.Obstacle([0.3, 0.0], "cup")]),
    ]
    fig, ax = plt.subplots()
    plot.generated_paths(cases, ax=ax)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    discs = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(discs) == 2
    for disc, case in zip(discs, ("case 1", "case 2")):
        assert to_rgba(disc.get_facecolor())[:3] == to_rgba(lines[case].get_color())[:3]
    labels = ax.get_legend_handles_labels()[1]
    assert {"goal", "marker", "cup", "DMP nominal"} <= set(labels)
    plt.close(fig)


def test_reward_map_has_no_ridges_and_equals_the_reward():
    """The map in the planner's frame: continuous along the path, and R(x) = Reward.value."""
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from lfd import plot
    from lfd.plot import _band

    s = np.linspace(0, 1, 40)
    nominal = np.column_stack([0.3 * s, 0.05 * np.sin(np.pi * s)])
    reward = lfd.Reward(Q=[50.0, 900.0], R_inv={"marker": [400.0, 4000.0]})
    obs = [lfd.Obstacle([0.15, 0.06], "marker")]
    xn, x, d = _band(nominal, (0, 1), 0.03, 400, 21)
    tr, ob = plot.reward_terms(reward, x.reshape(-1, 2), xn.reshape(-1, 2), obs)
    for i in (0, 57, 399 * 21 - 5):
        j = np.unravel_index(i, x.shape[:2])
        assert tr[i] + ob[i] == pytest.approx(reward.value(x[j], xn[j], obs), rel=1e-12, abs=1e-15)
    # Each point is its nominal point moved by d along the path's normal: the tracking term is
    # -d^2 n^T Q n, smooth along the path (a nearest-sample map jumps where the nearest sample changes).
    off = x - xn
    dist = np.abs(d)[:, None] * np.ones(x.shape[1])
    np.testing.assert_allclose(np.linalg.norm(off, axis=2), dist, rtol=0, atol=1e-15)
    tangent = np.gradient(xn[0], axis=0)
    assert np.abs(np.einsum("ank,nk->an", off, tangent)).max() < 1e-12
    n2 = (off / np.where(d == 0, 1, d)[:, None, None]) ** 2
    want = -(d**2)[:, None] * (n2 @ reward.Q)
    np.testing.assert_allclose(tr.reshape(x.shape[:2]), want, rtol=1e-9, atol=1e-15)


# --------------------------------------------------------------------------------------------------
# full pose (issue 13): orientations in the task file, the model file and the CSV


def _pose_demos():
    """Three noisy 2-D demos whose tool turns about z by up to 0.8 rad (and tilts slightly)."""
    rng = np.random.default_rng(1)
    s = np.linspace(0.0, 1.0, 40)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    demos = []
    for i in range(3):
        a = 0.8 * s * s * (3 - 2 * s) + 0.01 * rng.normal(size=40)
        b = 0.1 * s + 0.01 * rng.normal(size=40)
        # q = rot_z(a) rot_x(b), scalar first
        q = np.column_stack([
            np.cos(a / 2) * np.cos(b / 2), np.cos(a / 2) * np.sin(b / 2),
            np.sin(a / 2) * np.sin(b / 2), np.sin(a / 2) * np.cos(b / 2),
        ])  # fmt: skip
        q[1::3] *= -1  # the reader makes them sign-continuous
        pts = base + 0.0005 * rng.normal(size=base.shape)
        demos.append(lfd.Demo(pts, [lfd.Obstacle([0.06 + 0.04 * i, 0.002], "marker")], orientations=q))
    return demos


def _angle(a, b):
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1)), 0.0, 1.0))


@pytest.fixture(scope="module")
def pose_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli-pose")
    demos = _pose_demos()
    io.save_demos(d / "pose.json", demos)
    io.save_demos(d / "pose.npz", demos)
    for name in ("pose.json", "pose.npz"):
        res = run("fit", d / name, "-o", d / f"{name}-model.json", "--components", "3", "--max-iter", "3",
                  "--exclude-radius", "0.01", "--horizon", "6", "--quiet")  # fmt: skip
        assert res.returncode == 0, res.stderr
        assert "orientations: learnt" in res.stdout
    (d / "pose.json-model.json").rename(d / "pose-model.json")
    return d, demos


def test_fit_reads_orientations_and_reproduce_writes_them(tmp_path, pose_files):
    d, demos = pose_files
    data = json.loads((d / "pose-model.json").read_text())
    assert data["version"] == 2 and len(data["pose"]["nominal"]) == 40
    from_npz = json.loads((d / "pose.npz-model.json").read_text())
    assert from_npz["pose"] == data["pose"]  # the .npz task file carries the same orientations
    # the CLI's model is the in-memory model fitted on the task file's demos
    mem = lfd.TaskModel(n_components=3, exclude_radius=0.01, max_iter=3, mpc=lfd.MPC(horizon=6))
    mem.fit(io.load_demos(d / "pose.json"))
    model = lfd.TaskModel.load(d / "pose-model.json")
    np.testing.assert_array_equal(model.nominal_orientations_, mem.nominal_orientations_)
    goal_q = np.array([np.cos(0.7), 0.0, 0.0, np.sin(0.7)])  # 1.4 rad about z
    goal, obs = model.goal_ + [0.0, 0.01], [lfd.Obstacle([0.1, 0.0], "marker")]
    res = run("reproduce", d / "pose-model.json", "--goal", ",".join(repr(float(v)) for v in goal),
              "--obstacle", "marker:0.1,0.0", "--goal-orientation", ",".join(repr(float(v)) for v in goal_q),
              "-o", tmp_path / "pose.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = (tmp_path / "pose.csv").read_text().splitlines()
    assert lines[0] == "x,y,qw,qx,qy,qz"
    got = np.loadtxt(tmp_path / "pose.csv", delimiter=",", skiprows=1)
    path, q = mem.reproduce_pose(goal=goal, obstacles=obs, goal_orientation=goal_q)
    np.testing.assert_allclose(got[:, :2], path, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 2:], q, rtol=0, atol=1e-12)
    assert np.abs(np.linalg.norm(got[:, 2:], axis=1) - 1).max() < 1e-12
    assert np.all(np.sum(got[1:, 2:] * got[:-1, 2:], axis=1) > 0)  # sign-continuous
    assert _angle(got[-1, 2:], goal_q) < 1e-3
    assert _angle(got[0, 2:], mem.nominal_orientations_[0]) < 1e-12  # the model's start orientation

    # with a duration: t, positions, velocities, accelerations, then the orientations
    start_q = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])
    res = run("reproduce", d / "pose-model.json", "--duration", "2", "--start-orientation",
              ",".join(repr(float(v)) for v in start_q), "-o", tmp_path / "timed.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    header = "t,x,y,xd,yd,xdd,ydd,qw,qx,qy,qz,wx,wy,wz"
    assert (tmp_path / "timed.csv").read_text().splitlines()[0] == header
    got = np.loadtxt(tmp_path / "timed.csv", delimiter=",", skiprows=1)
    want = mem.reproduce(duration=2.0)
    timed = np.column_stack([want.t, want.x, want.xd, want.xdd])
    np.testing.assert_allclose(got[:, :7], timed, rtol=0, atol=1e-12)
    rot = mem.reproduce_orientations(start_orientation=start_q, duration=2.0)
    np.testing.assert_array_equal(rot.t, want.t)  # the positions' times
    np.testing.assert_array_equal(rot.q, mem.reproduce_orientations(start_orientation=start_q))
    np.testing.assert_allclose(got[:, 7:11], rot.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 11:], rot.omega, rtol=0, atol=1e-12)
    # the angular velocities are those of the unit-duration rollout over 2 s
    unit = mem.reproduce_orientations(start_orientation=start_q, duration=1.0)
    np.testing.assert_allclose(rot.omega * 2.0, unit.omega, rtol=1e-15, atol=1e-18)
    assert np.abs(np.linalg.norm(got[:, 7:11], axis=1) - 1).max() < 1e-12
    assert _angle(got[0, 7:11], start_q) < 1e-12
    assert _angle(got[-1, 7:11], mem.nominal_orientations_[-1]) < 1e-3


def test_reproduce_orientation_bad_input(files, fitted, pose_files):
    d, _ = pose_files
    pm = d / "pose-model.json"
    assert_one_line_error(run("reproduce", pm, "--goal-orientation", "1,0,0"), "--goal-orientation", code=1)
    assert_one_line_error(run("reproduce", pm, "--goal-orientation", "a,0,0,0"), "--goal-orientation", code=1)
    res = run("reproduce", pm, "--goal-orientation", "2,0,0,0")
    assert_one_line_error(res, "goal_orientation", "unit", code=1)
    res = run("reproduce", pm, "--start-orientation", "nan,0,0,0")
    assert_one_line_error(res, "--start-orientation", code=1)
    # negative components after the option are values, not options
    res = run("reproduce", pm, "--goal-orientation", "-1,0,0,0")
    assert res.returncode == 0, res.stderr
    # a position-only model has no orientation to carry
    assert_one_line_error(run("reproduce", files / "model.json", "--goal-orientation", "1,0,0,0"),
                          "--goal-orientation", "without orientations", code=1)  # fmt: skip
    res = run("reproduce", files / "model.json")
    assert res.returncode == 0 and res.stdout.splitlines()[0] == "x,y", res.stderr


def test_fit_warns_when_only_some_demos_have_orientations(tmp_path):
    demos = _pose_demos()
    mixed = [demos[0], lfd.Demo(demos[1].points, demos[1].obstacles), demos[2]]
    io.save_demos(tmp_path / "mixed.json", mixed)
    res = run("fit", tmp_path / "mixed.json", "-o", tmp_path / "m.json", "--components", "3",
              "--max-iter", "2", "--horizon", "6", "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("lfd: warning:")]
    assert len(warn) == 1 and "only 2 of 3 demos have orientations" in warn[0], res.stderr
    assert "orientations: learnt" not in res.stdout
    assert "pose" not in json.loads((tmp_path / "m.json").read_text())


def test_fit_demos_without_obstacles(tmp_path):
    t = np.linspace(0, 1, 80)
    demos = [lfd.Demo(np.column_stack([0.2 * t, 0.01 * np.sin(3 * t) + 1e-3 * i])) for i in range(4)]
    lfd.io.save_demos(tmp_path / "d.json", demos)
    r = run("fit", tmp_path / "d.json", "-o", tmp_path / "m.json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "classes: (none: the demos show no obstacle" in r.stdout
    m = lfd.TaskModel.load(tmp_path / "m.json")
    np.testing.assert_allclose(m.nominal_, np.mean([d.points for d in demos], axis=0), rtol=0, atol=1e-15)
# --------------------------------------------------------------------------------------------------
# issue 23: CSV demos as they are recorded, and the walls in the task file


def _csv_folder(folder, demos, rng=None):
    """One CSV file per demo (t, x, y, gripper; with ``rng`` the times are uneven), the obstacles aside."""
    folder.mkdir()
    for i, d in enumerate(demos):
        n = d.n_samples
        t = np.arange(n) * 0.01 if rng is None else np.cumsum(0.01 * (1 + 0.3 * rng.uniform(-1, 1, n)))
        rows = zip(t.tolist(), d.points.tolist())
        lines = ["t,x,y,gripper"] + [f"{ti!r},{p[0]!r},{p[1]!r},open" for ti, p in rows]
        (folder / f"trial{i:02d}.csv").write_text("\n".join(lines) + "\n")
    return folder


def _obstacles_csv(folder, demos):
    rows = ["demo,class,x,y"]
    for i, d in enumerate(demos):
        rows += [f"trial{i:02d},{o.cls},{','.join(map(repr, o.position.tolist()))}" for o in d.obstacles]
    (folder / "obstacles.csv").write_text("\n".join(rows) + "\n")


def _theta(path):
    return lfd.TaskModel.load(path).reward_.theta


def test_fit_reads_a_csv_folder_with_obstacles(tmp_path, scenario):
    demos = list(scenario.train)
    folder = _csv_folder(tmp_path / "trials", demos)
    _obstacles_csv(folder, demos)
    opts = ["--exclude-radius", "0.03", "--walls", "0.02", "--max-iter", "3", "--quiet"]
    res = run("fit", folder, "-o", tmp_path / "m.json", *opts)
    assert res.returncode == 0, res.stderr
    want = f"fitting 8 demos (8 obstacles) from {folder} (8 CSV files, sorted by name: trial00.csv, trial01"
    assert want in res.stdout, res.stdout
    # evenly sampled rows written with repr: the demos of the folder are the scenario's, bit for bit
    ref = lfd.TaskModel(exclude_radius=0.03, max_iter=3, mpc=lfd.MPC(d_bounds=(-0.02, 0.02))).fit(demos)
    np.testing.assert_array_equal(_theta(tmp_path / "m.json"), ref.reward_.theta)
    # a glob, and the files as the shell expands an unquoted glob: the same demos
    res = run("fit", folder / "trial*.csv", "-o", tmp_path / "g.json", *opts)
    assert res.returncode == 0, res.stderr
    np.testing.assert_array_equal(_theta(tmp_path / "g.json"), ref.reward_.theta)
    files = sorted(folder.glob("trial*.csv"))
    res = run("fit", *files, "-o", tmp_path / "l.json", *opts)
    assert res.returncode == 0, res.stderr
    assert "(8 CSV files, in the order given" in res.stdout
    np.testing.assert_array_equal(_theta(tmp_path / "l.json"), ref.reward_.theta)


def test_fit_reads_a_csv_folder_without_obstacles(tmp_path, scenario):
    """Recorded demos without obstacles, unevenly sampled: the mimic and imitate tiers alone.

    Needs TaskModel to fit demos without obstacles (a separate change; until it is merged the fit
    stops with "give at least one obstacle class to learn").
    """
    folder = _csv_folder(tmp_path / "plain", scenario.train[:4], rng=np.random.default_rng(0))
    res = run("fit", folder, "-o", tmp_path / "m.json", "--max-iter", "3", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "fitting 4 demos (0 obstacles)" in res.stdout
    model = lfd.TaskModel.load(tmp_path / "m.json")
    assert model.classes_ == () and model.nominal_.shape == (scenario.n_samples, 2)


def test_fit_csv_errors_are_one_line(tmp_path, scenario):
    (tmp_path / "empty").mkdir()
    res = run("fit", tmp_path / "empty", "-o", tmp_path / "m.json")
    assert_one_line_error(res, "empty: a folder without CSV demo files", code=1)
    res = run("fit", tmp_path / "nothing" / "*.csv", "-o", tmp_path / "m.json")
    assert_one_line_error(res, "matches no file", code=1)
    folder = _csv_folder(tmp_path / "bad", scenario.train[:2])
    text = (folder / "trial01.csv").read_text().splitlines()
    text[5] = text[5].replace(",open", "").replace(",", ",oops,", 1)
    (folder / "trial01.csv").write_text("\n".join(text))
    res = run("fit", folder, "-o", tmp_path / "m.json")
    assert_one_line_error(res, "trial01.csv: line 6", code=1)
    assert_one_line_error(run("fit", folder / "trial00.csv", tmp_path / "x.json", "-o", tmp_path / "m.json"),
                          "x.json", "not a .csv file", code=1)  # fmt: skip
    assert not (tmp_path / "m.json").exists()


@pytest.fixture(scope="module")
def walled(files, scenario):
    """The corridor's training demos saved with the scenario's MPC (its walls, +-0.02)."""
    io.save_demos(files / "walled.json", scenario.train, mpc=scenario.mpc)
    io.save_demos(files / "walled.npz", scenario.train, mpc=scenario.mpc)
    return files / "walled.json"


def test_fit_uses_the_walls_of_the_task_file(tmp_path, files, fitted, walled):
    res = run("fit", walled, "-o", tmp_path / "m.json", "--exclude-radius", "0.03", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "mpc: horizon 10, lag 0.5, walls (offset bounds) -0.02 to 0.02 m (the task file's)" in res.stdout
    # the same model as --walls 0.02 on the file without walls
    np.testing.assert_array_equal(_theta(tmp_path / "m.json"), _theta(files / "model.json"))
    assert lfd.TaskModel.load(tmp_path / "m.json").mpc == lfd.MPC(d_bounds=(-0.02, 0.02))
    res = run("fit", files / "walled.npz", "-o", tmp_path / "z.json", "--exclude-radius", "0.03", "--quiet")
    assert res.returncode == 0, res.stderr
    np.testing.assert_array_equal(_theta(tmp_path / "z.json"), _theta(files / "model.json"))


def test_the_command_line_wins_over_the_task_file(tmp_path, walled):
    res = run("fit", walled, "-o", tmp_path / "w.json", "--walls", "0.05", "--horizon", "6",
              "--max-iter", "2", "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    want = "mpc: horizon 6, lag 0.5, walls (offset bounds) -0.05 to 0.05 m (the task file's; the command"
    assert f"{want} line's --horizon, --walls)" in res.stdout, res.stdout
    assert lfd.TaskModel.load(tmp_path / "w.json").mpc == lfd.MPC(horizon=6, d_bounds=(-0.05, 0.05))
    res = run("fit", walled, "-o", tmp_path / "d.json", "--d-bounds", "-0.01,0.03", "--lag", "0.3",
              "--max-iter", "2", "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert lfd.TaskModel.load(tmp_path / "d.json").mpc == lfd.MPC(lag=0.3, d_bounds=(-0.01, 0.03))
    for name in ("--walls", "--d-bounds", "--horizon", "--lag"):
        assert name in " ".join(run("fit", "--help").stdout.split())
    assert "the command line gives none; an option given on the command line wins" in " ".join(
        run("fit", "--help").stdout.split()
    )


def test_demo_saves_a_task_file_that_lfd_fit_fits_to_the_same_model(tmp_path, scenario):
    task_file = tmp_path / "corridor.json"
    res = run("demo", "--save-task", task_file, "--no-figure", "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"task file: {task_file} (8 training demos and their MPC settings, the walls)" in res.stdout
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("the same model from it: "))
    command = shlex.split(line.split(": ", 1)[1])
    assert command[:5] == ["lfd", "fit", str(task_file), "-o", "model.json"]
    task = io.load_task(task_file)
    assert task.mpc == scenario.mpc and len(task.demos) == len(scenario.train)
    for a, b in zip(task.demos, scenario.train):
        np.testing.assert_array_equal(a.points, b.points)
        assert a.obstacles == b.obstacles
    res = run(*command[1:], "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    model = lfd.TaskModel.load(tmp_path / "model.json")
    ref, _ = experiments.fit_model(scenarios.corridor(0), seed=0)  # the model lfd demo fits
    assert model.classes_ == ref.classes_
    np.testing.assert_allclose(model.reward_.Q, ref.reward_.Q, rtol=1e-9, atol=0)
    for c in ref.classes_:
        np.testing.assert_allclose(model.reward_.R_inv[c], ref.reward_.R_inv[c], rtol=1e-9, atol=0)
    assert_one_line_error(run("demo", "--save-task", tmp_path / "no" / "t.json", "--quiet"), "does not exist")
    assert_one_line_error(run("demo", "--save-task", tmp_path, "--quiet"), "is a folder")


def test_fit_options_reproduce_fit_model_for_both_scenarios():
    for name, classes in (("corridor", "marker"), ("sweep", "marker,cup")):
        sc = experiments.make_scenario(name, 0)
        opts = experiments.fit_options(sc, seed=3)
        assert opts == ["--components", "4", "--exclude-radius", "0.03", "--classes", classes, "--seed", "3"]


def test_tune_starts_from_the_walls_of_the_task_file(tmp_path, walled):
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps({"grid": {"n_components": [3]}, "model": {"max_iter": 2, "n_threads": 1}}))
    res = run("tune", walled, "--grid", grid, "--cv", "2", "-o", tmp_path / "best.json", "--quiet")
    assert res.returncode == 0, res.stderr
    assert lfd.TaskModel.load(tmp_path / "best.json").mpc == lfd.MPC(d_bounds=(-0.02, 0.02))
    base = {"max_iter": 2, "n_threads": 1, "mpc__d_bounds": [-0.04, 0.04]}
    grid.write_text(json.dumps({"grid": {"n_components": [3]}, "model": base}))
    res = run("tune", walled, "--grid", grid, "--cv", "2", "-o", tmp_path / "best.json", "--quiet")
    assert res.returncode == 0, res.stderr  # the grid file's settings win
    assert lfd.TaskModel.load(tmp_path / "best.json").mpc == lfd.MPC(d_bounds=(-0.04, 0.04))


# --------------------------------------------------------------------------------------------------
# via-points: --via T,X,Y[,Z] on reproduce and simulate


def _at(path, t):
    """The path at normalised time ``t`` (linear interpolation between samples)."""
    u = np.linspace(0.0, 1.0, len(path))
    return np.array([np.interp(t, u, path[:, j]) for j in range(path.shape[1])])


def test_reproduce_through_via_points(tmp_path, files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    via = [(0.3, np.array([0.08, 0.006])), (0.7, np.array([0.18, -0.005]))]
    res = run("reproduce", files / "model.json", "--via", "0.3,0.08,0.006", "--via", "0.7,0.18,-0.005",
              "-o", tmp_path / "via.csv", "--plot", tmp_path / "via.png")  # fmt: skip
    assert res.returncode == 0, res.stderr
    got = np.loadtxt(tmp_path / "via.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(got, model.reproduce(via=via))
    for t, x in via:
        assert np.linalg.norm(_at(got, t) - x) < 1e-6
    assert not np.allclose(got, model.reproduce())
    assert (tmp_path / "via.png").read_bytes()[:4] == b"\x89PNG"
    # with a duration and a negative first coordinate (the -0.x value is not taken for an option)
    res = run("reproduce", files / "model.json", "--via", "0.5,0.13,-0.004", "--duration", "2",
              "--start", "-0.001,0.0", "-o", tmp_path / "timed.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    got = np.loadtxt(tmp_path / "timed.csv", delimiter=",", skiprows=1)
    want = model.reproduce(start=[-0.001, 0.0], via=[(0.5, [0.13, -0.004])], duration=2.0)
    np.testing.assert_array_equal(got[:, 1:3], want.x)


def test_reproduce_via_bad_input(files, fitted):
    m = files / "model.json"
    for value, needle in (  # the text: the command line's; the values: the core's (`via`)
        ("0.5,0.13", "--via: expected T,X,Y"),
        ("0.5,a,0", "--via: expected T,X,Y"),
        ("0.5", "--via: expected T,X,Y"),
        ("0.5,0.1,0,0", "2-D"),
        ("0,0.1,0", "`via`: via-point 0: its time must lie strictly between 0 and 1"),
        ("1,0.1,0", "between 0 and 1"),
        ("1.5,0.1,0", "between 0 and 1"),
        ("0.5,nan,0", "--via: the numbers must be finite"),
        ("inf,0.1,0", "--via: the numbers must be finite"),
    ):
        assert_one_line_error(run("reproduce", m, "--via", value), "via", needle, code=1)
    res = run("reproduce", m, "--via", "0.6,0.1,0", "--via", "0.4,0.2,0")
    assert_one_line_error(res, "`via`", "via-point 1: times must increase", code=1)
    res = run("reproduce", m, "--via", "0.5,0.1,0", "--via", "0.5,0.2,0")
    assert_one_line_error(res, "`via`", "increase", code=1)
    assert_one_line_error(run("reproduce", m, "--via"), "--via", code=2)
    assert_one_line_error(run("simulate", m, "--via", "2,0.1,0"), "via", "between 0 and 1", code=1)


def test_simulate_through_a_via_point(tmp_path, files, fitted):
    model = lfd.TaskModel.load(files / "model.json")
    res = run("simulate", files / "model.json", "--via", "0.5,0.13,0.008", "-o", tmp_path / "run.csv")
    assert res.returncode == 0, res.stderr
    got = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    op = model.online(via=[(0.5, [0.13, 0.008])])
    ref = [op.position]
    while not op.done:
        ref.append(op.step(np.zeros((0, 2)), np.zeros((0, 2)), classes=[]))
    np.testing.assert_allclose(got[:, 1:], np.array(ref), rtol=0, atol=1e-15)
    # online, the timing along the path is the planner's own: the path (its segments) passes near it
    a, b = got[:-1, 1:], got[1:, 1:]
    s = np.clip(np.einsum("ij,ij->i", [0.13, 0.008] - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    assert np.min(np.linalg.norm(a + s[:, None] * (b - a) - [0.13, 0.008], axis=1)) < 2e-4


# --------------------------------------------------------------------------------------------------
# issue 25: one voice (every warning one format, the lengths' unit named); simulate's orientations


def test_every_warning_of_a_command_prints_as_one_lfd_warning_line(capsys):
    import warnings
    from types import SimpleNamespace

    from lfd import cli

    def command(args):
        warnings.warn("a library's\n  warning", UserWarning, stacklevel=1)  # not lfd's: the same format
        warnings.warn("lfd's own", lfd.LfdWarning, stacklevel=1)
        cli._warn("the command's")
        return 0

    assert cli._run_command(SimpleNamespace(func=command)) == 0
    assert capsys.readouterr().err.splitlines() == [
        "lfd: warning: a library's warning", "lfd: warning: lfd's own", "lfd: warning: the command's",
    ]  # fmt: skip


def test_simulate_names_the_units_and_writes_a_pose_models_orientations(tmp_path, files, fitted, pose_files):
    import re

    res = run("simulate", files / "model.json", "--obstacle", "marker:0.13,-0.06", "--velocity", "0,0.05",
              "-o", tmp_path / "run.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    number = r"[0-9.e+-]+"
    lines = res.stdout.splitlines()
    limits = rf"limits: max speed {number} m/s, max accel {number} m/s\^2; fastest tick {number} m/s"
    assert re.fullmatch(limits, lines[0]), lines[0]
    assert re.fullmatch(rf"\d+ ticks of {number} ms; smallest distance to an obstacle {number} m", lines[1])
    assert (tmp_path / "run.csv").read_text().splitlines()[0] == "t,x,y"
    d, _ = pose_files
    model = lfd.TaskModel.load(d / "pose-model.json")
    goal_q = np.array([np.cos(0.7), 0.0, 0.0, np.sin(0.7)])
    res = run("simulate", d / "pose-model.json", "--goal-orientation",
              ",".join(repr(float(v)) for v in goal_q), "-o", tmp_path / "pose.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "pose.csv").read_text().splitlines()[0] == "t,x,y,qw,qx,qy,qz"
    got = np.loadtxt(tmp_path / "pose.csv", delimiter=",", skiprows=1)
    op = model.online()  # the positions are the online run's, the orientations follow its phase
    ref, phases = [op.position], [op.phase]
    while not op.done:
        ref.append(op.step(np.zeros((0, 2)), np.zeros((0, 2)), classes=[]))
        phases.append(op.phase)
    np.testing.assert_allclose(got[:, 1:3], np.array(ref), rtol=0, atol=1e-15)
    q, want = got[:, 3:], model.reproduce_orientations(goal_orientation=goal_q)
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-12
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # sign-continuous
    at_samples = [(k, int(ph)) for k, ph in enumerate(phases) if ph == int(ph)]
    assert len(at_samples) >= len(want) // 2
    for k, i in at_samples:  # a tick at sample i of the nominal has the orientation of sample i
        assert _angle(q[k], want[i]) < 1e-9
    assert _angle(q[0], model.nominal_orientations_[0]) < 1e-12 and _angle(q[-1], goal_q) < 1e-3
    res = run("simulate", files / "model.json", "--goal-orientation", "1,0,0,0")
    assert_one_line_error(res, "--goal-orientation", "without orientations", code=1)
