"""Section ``ioc`` of ``benches/compare.py``: the whole lfd.IOC fit against the numpy/scipy baseline.

Cases: the corridor (8 training demos, one class) and the sweep (8 training demos, two classes),
noisy demos (``noise=0.002``) around the true nominal path, one start from the truth off by a factor
3 (``Q / 3``, ``R_inv * 3``), the exact gradient in lfd and central finite differences in the
baseline (scipy L-BFGS-B over log theta, forward solves one after the other).

The baseline fit takes minutes; it is run for a time budget (a few iterations), and its whole-fit
time is extrapolated as (its seconds per iteration) x (the iterations lfd needed); the note says so.
"""

from __future__ import annotations

import time

import numpy as np

import baseline_ioc
import lfd
from lfd.paper import scenarios


def _start(sc):
    q = np.asarray(sc.reward.Q, dtype=float) / 3.0
    r = {c: np.asarray(sc.reward.R_inv[c], dtype=float) * 3.0 for c in sc.classes}
    return lfd.Reward(Q=q, R_inv=r)


def run(quick: bool) -> list:
    if not hasattr(lfd, "IOC"):
        print("compare_ioc: lfd.IOC is not available in this build; section skipped")
        return []
    rows = []
    budget = 20.0 if quick else 60.0
    for name in ("corridor", "sweep"):
        sc = getattr(scenarios, name)(0)
        init = _start(sc)
        ioc = lfd.IOC(classes=list(sc.classes), mpc=sc.mpc, n_starts=1, seed=0, init=init)
        # the same loss first: lfd's and the baseline's eq. 6 at the start
        l_lfd = ioc.loss(init, list(sc.train), sc.nominal)[0]
        l_base = baseline_ioc.loss(baseline_ioc.theta_of(init, sc.classes), list(sc.train), sc.nominal,
                                   list(sc.classes), sc.mpc)  # fmt: skip
        if abs(l_lfd - l_base) > 1e-6 * abs(l_base):
            raise AssertionError(f"{name}: lfd loss {l_lfd!r} != baseline loss {l_base!r} at the start")
        t0 = time.perf_counter()
        fitted = ioc.fit(list(sc.train), sc.nominal)
        t_lfd = time.perf_counter() - t0
        rep = ioc.report_
        its = int(rep.n_iterations)
        solves = int(rep.n_forward)
        base = baseline_ioc.fit(list(sc.train), sc.nominal, list(sc.classes), init, mpc=sc.mpc,
                                max_iter=200, max_time=budget)  # fmt: skip
        per_it = base["seconds"] / max(base["iterations"], 1)
        if base["stopped_early"]:
            t_base = per_it * max(its, 1)
            how = f"extrapolated: {base['iterations']} iterations in {base['seconds']:.0f} s"
        else:
            t_base = base["seconds"]
            how = f"whole fit: {base['iterations']} iterations"
        if base["stopped_early"]:
            agree = f"same start loss {l_lfd:.6g}"
        else:
            gap = float(np.max(np.abs(np.asarray(fitted.theta) - base["theta"])))
            agree = f"same start loss; final |dtheta| {gap:.2g}"
        note = (f"lfd {its} it, {solves} solves, loss {rep.loss:.3g}; baseline {how}, "
                f"{base['forward_solves']} solves; {agree}")  # fmt: skip
        rows.append(dict(task="IOC fit (8 demos)", case=name, lfd_s=t_lfd, peer="scipy L-BFGS-B + FD",
                         peer_s=t_base, note=note))  # fmt: skip
        rows.append(dict(task="IOC per iteration", case=name, lfd_s=t_lfd / max(its, 1),
                         peer="scipy L-BFGS-B + FD", peer_s=per_it))  # fmt: skip
    return rows
