"""Imitate tier: lfd.DMP against movement_primitives and pydmps (``python benches/compare.py dmp``).

Imitate (fit) and rollout of a 1000-step 2-D trajectory with 10, 50 and 100 basis functions, each
peer against lfd configured to do the same work:

- movement_primitives 0.9 (``DMP.imitate`` and ``DMP.open_loop`` with its compiled
  ``rk4-cython`` step) against ``lfd.DMP.movement_primitives_compatible(n)`` (ridge least squares,
  overlap 0.8, the same RK4 step; its rollout equals movement_primitives' within 1e-6);
- pydmps 0.2 (``DMPs_discrete.imitate_path`` / ``rollout``: 2002 form, LWR, Euler at dt = 1 ms)
  against ``lfd.DMP(n, formulation="2002", regression="lwr")`` with its integrator set to Euler
  (a fixed core field since issue 25, set here as a model file records it);
- lfd's defaults (least squares with the start compensation): a fit and its first rollout from rest
  (which computes the compensation's gains) against movement_primitives' imitate + open_loop, with
  both rollouts' rms distance to the path;
- a batch of 1000 rollouts to different (start, goal) pairs: lfd's ``rollout_batch`` against
  1000 ``open_loop`` calls of movement_primitives (timed on 20, scaled to 1000) and against a
  Python loop of lfd ``rollout`` calls.
"""

from __future__ import annotations

import contextlib
import io
import json
import warnings

import numpy as np

import lfd
from compare import median_time

N = 1000


def _path():
    t = np.linspace(0.0, 1.0, N)
    y = np.column_stack([np.sin(3 * t) + 0.5 * t, t**2 + np.cos(5 * t)])
    return t, y, float(t[1])


def run(quick: bool) -> list[dict]:
    rows = []
    t, y, dt = _path()
    sizes = (10, 50) if quick else (10, 50, 100)
    rep = 3 if quick else 7
    try:
        from movement_primitives.dmp import DMP as MPDMP
        from movement_primitives.dmp._dmp import DMP_STEP_FUNCTIONS
    except ImportError:  # pragma: no cover - the bench extra installs it
        MPDMP = None
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import pydmps.dmp_discrete as pyd
    except ImportError:  # pragma: no cover
        pyd = None

    for n in sizes:
        case = f"T={N} d=2 n_basis={n}"
        lm = lfd.DMP.movement_primitives_compatible(n)
        lfd_fit = median_time(lambda lm=lm: lm.fit(y, dt), repeat=rep, number=5)
        lfd_roll = median_time(lambda lm=lm: lm.rollout(), repeat=rep, number=5)
        if MPDMP is not None:
            step = "rk4-cython" if "rk4-cython" in DMP_STEP_FUNCTIONS else "rk4"
            md = MPDMP(2, execution_time=t[-1], dt=dt, n_weights_per_dim=n)
            mp_fit = median_time(lambda md=md: md.imitate(t, y), repeat=rep)
            mp_roll = median_time(lambda md=md, step=step: md.open_loop(step_function=step), repeat=rep)
            err = np.abs(md.open_loop(step_function=step)[1][:N] - lm.rollout()[0]).max()
            note = f"same config; max |y_lfd - y_mp| = {err:.1e}"
            rows.append(dict(task="dmp imitate", case=case, lfd_s=lfd_fit, peer="movement_primitives",
                             peer_s=mp_fit, note=note))  # fmt: skip
            rows.append(dict(task="dmp rollout", case=case, lfd_s=lfd_roll, peer=f"mp ({step})",
                             peer_s=mp_roll, note=note))  # fmt: skip
            rms = lambda a: float(np.sqrt(np.mean(np.sum((a - y) ** 2, axis=1))))  # noqa: E731
            # lfd's defaults (least squares, start compensation): fit + the first rollout from rest
            # (which computes the compensation's gains) against imitate + open_loop
            ldef = lfd.DMP(n)
            ldef_s = median_time(lambda n=n: lfd.DMP(n).fit(y, dt).rollout(), repeat=rep, number=5)

            def mp_both(md=md, step=step):
                md.imitate(t, y)
                return md.open_loop(step_function=step)

            mp_both_s = median_time(mp_both, repeat=rep)
            note = (f"defaults; rms from rest lfd {rms(ldef.fit(y, dt).rollout()[0]):.1e}, "
                    f"mp {rms(md.open_loop(step_function=step)[1][:N]):.1e}")  # fmt: skip
            rows.append(dict(task="dmp fit + first rollout (defaults)", case=case, lfd_s=ldef_s,
                             peer="mp imitate + open_loop", peer_s=mp_both_s, note=note))  # fmt: skip
        if pyd is not None:
            core = json.loads(lfd._core.DmpParams(n_basis=n, formulation="2002", regression="lwr").to_json())
            ld = lfd.DMP._from_params({**core, "integrator": "euler"})
            lfd_fit2 = median_time(lambda ld=ld: ld.fit(y, dt), repeat=rep, number=5)
            lfd_roll2 = median_time(lambda ld=ld: ld.rollout(), repeat=rep, number=5)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pd = pyd.DMPs_discrete(n_dmps=2, n_bfs=n, dt=1.0 / N)
                pd_fit = median_time(lambda pd=pd: pd.imitate_path(y.T), repeat=max(1, rep // 2))
                pd_roll = median_time(lambda pd=pd: pd.rollout(), repeat=rep)
            note = "lfd: 2002 form, LWR, Euler"
            rows.append(dict(task="dmp imitate", case=case, lfd_s=lfd_fit2, peer="pydmps", peer_s=pd_fit,
                             note=note))  # fmt: skip
            rows.append(dict(task="dmp rollout", case=case, lfd_s=lfd_roll2, peer="pydmps", peer_s=pd_roll,
                             note=note))  # fmt: skip

    # A batch of rollouts to 1000 (start, goal) pairs.
    n, batch = 50, 1000
    rng = np.random.default_rng(0)
    starts = y[0] + rng.normal(0.0, 0.5, size=(batch, 2))
    goals = y[-1] + rng.normal(0.0, 0.5, size=(batch, 2))
    lm = lfd.DMP.movement_primitives_compatible(n).fit(y, dt)
    case = f"{batch} x T={N} d=2 n_basis={n}"
    lfd_batch = median_time(lambda: lm.rollout_batch(starts, goals), repeat=3 if quick else 5)
    loop = median_time(lambda: [lm.rollout(s, g) for s, g in zip(starts, goals)], repeat=3)
    rows.append(dict(task="dmp rollout_batch", case=case, lfd_s=lfd_batch, peer="lfd rollout() loop",
                     peer_s=loop, note="shared forcing profile, rayon"))  # fmt: skip
    if MPDMP is not None:
        md = MPDMP(2, execution_time=t[-1], dt=dt, n_weights_per_dim=n)
        md.imitate(t, y)
        k = 20

        def mp_batch():
            for s, g in zip(starts[:k], goals[:k]):
                md.configure(start_y=s, goal_y=g)
                md.open_loop(step_function=step)

        mp_s = median_time(mp_batch, repeat=3) * batch / k
        rows.append(dict(task="dmp rollout_batch", case=case, lfd_s=lfd_batch, peer=f"mp ({step}) loop",
                         peer_s=mp_s, note=f"mp timed on {k} rollouts, scaled to {batch}"))  # fmt: skip
    return rows
