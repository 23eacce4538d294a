"""Generalisation of the DMP forms: ``python benches/dmp_generalisation.py``.

For the GMR nominal of the corridor and sweep scenarios (seed 0, ``n_components=4``,
``exclude_radius=0.03``), each form ("2002", "2013", "invariant", "hybrid"; defaults otherwise, started with
the learnt start velocity) is rolled out to the nominal's start and goal and to the start or the
goal moved by delta in x or in y. Printed: the rms displacement of the path divided by delta (the
mean and the worst of the four moves; about 0.5-1 is what a move of one end should give, the
corridor's start and goal are level in y), and the rms distance to the nominal at its own start
and goal. The table is in docs/imitate.md.
"""

from __future__ import annotations

import numpy as np

import lfd

FORMS = ("2002", "2013", "invariant", "hybrid")
DELTAS = (1e-3, 5e-3, 2e-2)  # metres


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def nominal(kind, seed=0):
    sc = getattr(lfd.paper.scenarios, kind)(seed=seed)
    nom = lfd.nominal_path(sc.train, n_components=4, exclude_radius=0.03)
    t = np.asarray(nom.times)
    return np.asarray(nom.mean), float(t[1] - t[0])


def main():
    print(
        f"{'scenario':9} {'form':10} {'own (mm)':>9} "
        + " ".join(f"{'d=' + f'{1e3 * d:g}mm':>15}" for d in DELTAS)
    )
    print(f"{'':9} {'':10} {'':>9} " + " ".join(f"{'mean / worst':>15}" for _ in DELTAS))
    for kind in ("corridor", "sweep"):
        y0, dt = nominal(kind)
        start, goal = y0[0], y0[-1]
        for form in FORMS:
            m = lfd.DMP(formulation=form).fit(y0, dt)
            y = m.rollout(start_velocity="learnt")[0]
            cells = []
            for d in DELTAS:
                ratios = []
                for which in ("start", "goal"):
                    for axis in (0, 1):
                        s, g = start.copy(), goal.copy()
                        (s if which == "start" else g)[axis] += d
                        ratios.append(rms(m.rollout(s, g, start_velocity="learnt")[0], y) / d)
                cells.append(f"{np.mean(ratios):7.2f} / {max(ratios):5.2f}")
            print(f"{kind:9} {form:10} {1e3 * rms(y, y0):9.3f} " + " ".join(f"{c:>15}" for c in cells))


if __name__ == "__main__":
    main()
