"""Every long call answers Ctrl-C: SIGINT sent during the call raises KeyboardInterrupt.

Each case runs in a subprocess that sets up its data, prints "ready", then repeats the long call in
a loop that only an interrupt ends (each call is also sized to run for seconds to minutes, so the
signal lands inside one). A watcher thread in the child prints "inside" once it sees the main thread
on the call's line (it runs then only because the call released the GIL); the test then sends
SIGINT. So no case can finish before the signal, on any
machine, and the signal always lands inside an lfd call. The test requires, for every case, that
the child catches KeyboardInterrupt (it prints "interrupted" with the time) and exits cleanly (code
0), both within a generous 10 s of the signal (no timed tests; the target is 0.2 s: run with ``-s``
to see each measured latency; docs/reliability.md reports them). A call that kept the GIL would
never print "inside": the test fails after its 300 s wait (not on a fast machine only).

The cases of the core's reliability tests and of the fuzz suite's system tests, in one place.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import sigint_default

BOUND_S = 10.0
#: how long the child may take to report that it is inside the call (a hang guard, not a timing:
#: the child reports within a second on any machine unless a call keeps the GIL)
WAIT_INSIDE_S = 300.0

#: name -> (setup, built before "ready" so that SIGINT lands in the call; the long call)
LONG_CALLS = {
    # EM: 200 000 x 3 points, K = 8, tol 0: never converges
    "gmm_fit": (
        "",
        "lfd.GaussianMixture(8, tol=0.0, max_iter=10**6, seed=0).fit("
        "np.random.default_rng(0).normal(size=(200_000, 3)))",
    ),
    "gmm_fit_data_built_before": (
        "X = np.random.default_rng(0).normal(size=(200_000, 3))",
        "lfd.GaussianMixture(8, max_iter=1_000_000, tol=0.0, seed=0).fit(X)",
    ),
    # 40 000 samples of a 500-D Gaussian: ~5e9 flops in `L z`, 160 MB of output
    "gmm_sample": (
        "BIG_GMM = lfd.GaussianMixture.from_parameters([1.0], np.zeros((1, 500)), np.eye(500)[None])",
        "BIG_GMM.sample(40_000, seed=0)",
    ),
    "dmp_rollout_3d_substeps": (
        "",
        # substeps is a fixed core field (issue 25): set as a model file records it
        "lfd.DMP._from_params({**__import__('json').loads(lfd._core.DmpParams(n_basis=100).to_json()), "
        "'substeps': 100}).fit(np.linspace(0, 1, 50)[:, None] * [1.0, 2.0, 3.0], "
        "dt=0.02).rollout(n_steps=999_000)",
    ),
    "dmp_rollout_20m_steps": (
        "t = np.linspace(0, 1, 200); d = lfd.DMP().fit(np.column_stack([t * t, np.sin(t)]), dt=0.005)",
        "d.rollout(n_steps=20_000_000)",
    ),
    # least squares with 3000 basis functions: the Gram accumulation polls; the dense solve
    # (~10 s uninterrupted) runs on a helper thread while the call polls
    "dmp_fit_least_squares": (
        "t = np.linspace(0, 1, 200_000); P = np.column_stack([np.sin(3 * t), t * t, np.cos(2 * t)])",
        "lfd.DMP(n_basis=3000, regression='ls').fit(P, dt=t[1])",
    ),
    "nominal_path_20_demos": (
        "BIG_DEMOS = [lfd.Demo(np.random.default_rng(i).normal(size=(200_000, 2))) for i in range(20)]",
        "lfd.nominal_path(BIG_DEMOS, n_components=16)",
    ),
    "nominal_path_8_demos_3d": (
        "s = np.linspace(0, 1, 150_000); rng = np.random.default_rng(0)\n"
        "noise = lambda: 0.01 * rng.normal(size=s.size)\n"
        "demos = [np.column_stack([s, np.sin(3 * s) + noise(), s * s]) for _ in range(8)]",
        "lfd.nominal_path(demos, n_components=12)",
    ),
    # one MPC step of a 1000-step horizon on a 20 000-sample nominal: the dense step system polls
    "plan_long_horizon": (
        "t = np.linspace(0, 1, 20_000); nom = np.column_stack([t, 0.05 * np.sin(3 * t)])\n"
        "obs = [lfd.Obstacle(nom[i] + [0.0, 0.002], 'marker') for i in (200, 5000, 12000)]\n"
        "rw = lfd.Reward([200.0, 200.0], {'marker': [475.8, 8576.3]})",
        "lfd.plan(nom, obs, rw, lfd.MPC(horizon=1000))",
    ),
    "plan_batch_long_nominal": (
        "LONG_NOM = np.column_stack([np.linspace(0, 1, 3000), 0.01 * np.sin(np.linspace(0, 3, 3000))])",
        "lfd.plan_batch(LONG_NOM, [[lfd.Obstacle(LONG_NOM[1500] + [0, 0.003], 'marker')]] * 2000, "
        "lfd.Reward([200., 200.], {'marker': [475.8, 8576.3]}), lfd.MPC(horizon=20))",
    ),
    "plan_batch_corridor_x64": (
        "sc = lfd.paper.scenarios.corridor(seed=0, n_samples=400)\n"
        "envs = [list(d.obstacles) for d in sc.train] * 64",
        "lfd.plan_batch(sc.nominal, envs, sc.reward, lfd.MPC(horizon=40))",
    ),
    "task_fit": (
        "sc = lfd.paper.scenarios.corridor(seed=0)",
        "lfd.TaskModel(mpc=sc.mpc, max_iter=100_000, n_starts=64).fit(sc.train)",
    ),
    "reproduce_batch": (
        "sc = lfd.paper.scenarios.corridor(seed=0)\n"
        "MODEL = lfd.TaskModel(mpc=sc.mpc, max_iter=2, exclude_radius=0.04).fit(sc.train)",
        "MODEL.reproduce_batch(MODEL.start_, MODEL.goal_, [list(sc.test[0].obstacles)] * 50_000)",
    ),
}


def _child(setup: str, call: str) -> list[str]:
    # The watcher reports "inside" once it sees the main thread on the call's line (the only line of
    # _long's loop body; lfd's own Python frames may stand above it): the call is running, and the
    # GIL is free for other threads.
    code = f"""
import sys, threading, time, numpy as np, lfd
{setup}

def _long():
    while True:
        {call}

_LINE = _long.__code__.co_firstlineno + 2
_MAIN = threading.main_thread().ident

def _inside():
    f = sys._current_frames().get(_MAIN)
    while f is not None and f.f_code is not _long.__code__:
        f = f.f_back
    return f is not None and f.f_lineno == _LINE

def _watch():
    while not _inside():
        time.sleep(0.01)
    time.sleep(0.5)  # past the arguments' own numpy work, well into the call (or the next one)
    print("inside", flush=True)

print("ready", flush=True)
threading.Thread(target=_watch, daemon=True).start()
try:
    _long()
except KeyboardInterrupt:
    print("interrupted", time.monotonic(), flush=True)
    sys.exit(0)
"""
    return [sys.executable, "-c", code]


def _readline(proc, timeout: float) -> str:
    """The child's next stdout line ('' at its end or after ``timeout`` s)."""
    lines: list = []
    reader = threading.Thread(target=lambda: lines.append(proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    return lines[0].strip() if lines else ""


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery")
@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_long_calls_answer_ctrl_c(name):
    proc = subprocess.Popen(
        _child(*LONG_CALLS[name]), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=sigint_default,
    )
    try:
        line = proc.stdout.readline().strip()
        if line != "ready":
            proc.kill()
            pytest.fail(f"{name}: the setup failed: {line!r} {proc.stderr.read()[-2000:]}")
        inside = _readline(proc, WAIT_INSIDE_S)
        if inside != "inside":
            pytest.fail(f"{name}: the child never stood inside the call with the GIL free: {inside!r}")
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=BOUND_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{name}: the child did not exit within {BOUND_S} s of SIGINT")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    words = out.split()
    assert proc.returncode == 0 and words[:1] == ["interrupted"], (name, proc.returncode, out, err[-2000:])
    latency = float(words[1]) - sent
    print(f"\n{name}: KeyboardInterrupt {latency:.3f} s after SIGINT")
    assert latency < BOUND_S
