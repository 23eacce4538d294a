"""Grid search over demos on the three backends: ``python benches/compare.py tune [--quick]``.

A grid of 24 candidates (n_components 2-5 x exclude_radius 0 / 0.02 / 0.04 x DMP form invariant /
2013) times 8 leave-one-out folds (the corridor scenario, seed 0: 192 fits of a TaskModel with 10
IOC iterations, one thread per fit) on ``serial``, ``threads`` (2 workers) and ``ray`` (a local
Ray with 2 CPUs, joblib's Ray backend), checking that the three give the same fold scores. Rows
(the driver's ``lfd_s`` / ``peer_s`` columns, ratio = peer / lfd):

- ``tune 24x8 LOO``: the whole search's wall time per backend against serial (ratio = speed-up),
  with fits per second in the note;
- ``ray task round trip``: ``ray.get(f.remote())`` of a task that does nothing (median);
- ``ray fit overhead``: one fold's fit + score as a Ray task (a whole ``cross_validate`` call on
  joblib's Ray backend: its pool of Ray actors, the model, demos and scorer pickled, the task, the
  result back) against the same in this process (medians); the note gives the round trip minus the
  fit + score time measured inside the worker: the overhead per call of an lfd fit on Ray.

Run alone (``python benches/compare_tune.py [--quick]``) it prints the same rows. ``--quick``: 8
candidates x 4 folds.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

import lfd
from lfd import model_selection as ms
from lfd.paper import scenarios

GRID = {
    "n_components": [2, 3, 4, 5],
    "exclude_radius": [0.0, 0.02, 0.04],
    "dmp__formulation": ["invariant", "2013"],
}
QUICK_GRID = {"n_components": [2, 3, 4, 5], "dmp__formulation": ["invariant", "2013"]}
WORKERS = 2


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _noop():
    return None


def run(quick: bool = False) -> list:
    sc = scenarios.corridor(0)
    demos = list(sc.train)
    if quick:
        demos = demos[:4]
    model = lfd.TaskModel(mpc=sc.mpc, classes=list(sc.classes), max_iter=10, n_threads=1,
                          dmp=lfd.DMP(formulation="invariant"))  # fmt: skip
    grid = QUICK_GRID if quick else GRID
    n_candidates = int(np.prod([len(v) for v in grid.values()]))
    n_tasks = n_candidates * len(demos)
    what = f"tune {n_candidates}x{len(demos)} LOO"
    rows, results = [], {}
    for backend in ("serial", "threads", "ray"):
        if backend == "ray":
            try:
                import ray
            except ImportError:
                rows.append({"task": what, "case": "ray", "lfd_s": float("nan"), "note": "ray not installed"})
                continue
            if not ray.is_initialized():
                ray.init(num_cpus=WORKERS, include_dashboard=False, log_to_driver=False)
            ms.cross_validate(model, demos[:3], cv=[([0, 1], [2])], backend="ray")  # warm the workers
        n_jobs = None if backend == "serial" else WORKERS
        t0 = time.perf_counter()
        s = ms.grid_search(model, grid, demos, cv="loo", backend=backend, n_jobs=n_jobs)
        results[backend] = (time.perf_counter() - t0, s)
    serial_s = results["serial"][0]
    ref = results["serial"][1]
    splits = [f"split{f}_test_neg_mse_r" for f in range(len(demos))]
    for backend, (secs, s) in results.items():
        a, b = (np.array([x.cv_results_[k] for k in splits]) for x in (ref, s))
        if not np.allclose(a, b, rtol=1e-12, atol=0):
            raise AssertionError(f"{backend}: fold scores differ from serial")
        fit_s = float(np.mean(s.cv_results_["mean_fit_time"]))
        rows.append({
            "task": what, "case": backend if backend == "serial" else f"{backend} ({WORKERS})", "lfd_s": secs,
            "peer": "serial", "peer_s": serial_s,
            "note": f"{n_tasks / secs:.1f} fits/s, mean fit {fit_s * 1e3:.0f} ms, best {s.best_params_}",
        })  # fmt: skip
    if "ray" in results:
        import ray

        noop = ray.remote(_noop)
        ray.get(noop.remote())
        trip = _median(lambda: ray.get(noop.remote()), 50 if quick else 200)
        rows.append({"task": "ray task round trip", "case": "trivial task", "lfd_s": trip})
        fold = [(np.arange(1, len(demos)), np.array([0]))]
        inside = []

        def remote_fold():
            r = ms.cross_validate(model, demos, cv=fold, backend="ray", n_jobs=WORKERS)  # 1: in this process
            inside.append(r["fit_time"][0] + r["score_time"][0])

        def local_fold():
            ms.cross_validate(model, demos, cv=fold)

        repeat = 5 if quick else 15
        here = _median(local_fold, repeat)
        there = _median(remote_fold, repeat)
        worker = float(np.median(inside))
        rows.append({
            "task": "ray fit overhead", "case": "one fold as a ray task", "lfd_s": there,
            "peer": "same in-process", "peer_s": here,
            "note": f"fit + score in the worker {worker * 1e3:.0f} ms: overhead "
                    f"{(there - worker) * 1e3:.1f} ms per task (round trip minus the worker's own time)",
        })  # fmt: skip
        ray.shutdown()
    return rows


def threads_interleave() -> str:
    """Two fits in two threads: their IOC iterations interleave (the GIL is released in a fit).

    Each fit's callback logs which fit it is; were the GIL held through a fit, the second fit's
    iterations would all come after the first's.
    """
    import threading

    sc = scenarios.corridor(0)
    demos = list(sc.train)
    log = []

    def fit(tag):
        model = lfd.TaskModel(mpc=sc.mpc, n_threads=1, max_iter=30)
        model.fit(demos, callback=lambda i, loss: log.append(tag))

    threads = [threading.Thread(target=fit, args=(k,)) for k in "AB"]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seq = "".join(log)
    switches = sum(a != b for a, b in zip(seq, seq[1:]))
    secs = time.perf_counter() - t0
    return f"two fits in two threads, {secs:.2f} s: iterations {seq} ({switches} switches)"


if __name__ == "__main__":
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    print(threads_interleave())
    for r in run("--quick" in sys.argv[1:]):
        peer = f"  {r['peer']} {r['peer_s']:.4f} s" if r.get("peer_s") else ""
        print(f"{r['task']:22} {r['case']:24} {r['lfd_s']:.4f} s{peer}  {r.get('note', '')}")
