"""The numbers of docs/scenarios.md: ``python benches/scenario_study.py [--seeds N]``.

1. Each scenario's geometry with the truth (seed 0, noise-free): deflections, return to the nominal,
   rejected layouts, and the error of the GMR nominal learnt from the noisy training demos.
2. The whole emulate pipeline per seed: GMR nominal (K = 4) of the 8 noisy training demos, lfd.IOC
   (2 starts) on them, then on the 4 test environments (the nominal carried to the test goal by
   ``scenarios.goal_scaled``): MSE_R of the learnt reward against the true reward around the same
   nominal, MSE_av, and the precision Pr; also with ``mismatch=True`` (demos not from the model).
"""

from __future__ import annotations

import argparse

import numpy as np

import lfd
from lfd import metrics
from lfd.paper import scenarios


def geometry() -> None:
    for name in ("corridor", "sweep"):
        sc = getattr(scenarios, name)(0, noise=0.0)
        noms = [sc.nominal] * len(sc.train) + list(sc.test_nominals)
        dev = [np.linalg.norm(c - n, axis=1) for c, n in zip(sc.train_paths + sc.test_paths, noms)]
        ext = []
        for n, d in zip(noms, dev):
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(n, axis=0), axis=1))])
            ext.append(np.ptp(s[d > 1e-3]) * 100)
        length = np.sum(np.linalg.norm(np.diff(sc.nominal, axis=0), axis=1)) * 100
        lo, hi = min(d.max() for d in dev) * 1e3, max(d.max() for d in dev) * 1e3
        end = max(d[-1] for d in dev) * 1e3
        print(f"{name}: T={sc.n_samples}, nominal {length:.1f} cm; largest deviation per demo "
              f"{lo:.1f}-{hi:.1f} mm, over {min(ext):.1f}-{max(ext):.1f} cm of arc (> 1 mm); end offset "
              f"<= {end:.3f} mm; rejected layouts {sc.metadata['rejected_layouts']}")  # fmt: skip
        noisy = getattr(scenarios, name)(0)
        mean, _ = lfd.nominal_path(list(noisy.train), n_components=4, seed=0)
        e = np.linalg.norm(np.asarray(mean) - noisy.nominal, axis=1)
        rms = np.sqrt(np.mean(e**2)) * 1e3
        print(f"  GMR (K=4) nominal of the 8 noisy training demos: error rms {rms:.2f} mm, "
              f"max {e.max() * 1e3:.2f} mm")  # fmt: skip


def pipeline(name: str, seed: int, mismatch: bool) -> dict:
    sc = getattr(scenarios, name)(seed, mismatch=mismatch)
    mean, _ = lfd.nominal_path(list(sc.train), n_components=4, seed=0)
    nominal = np.asarray(mean)
    ioc = lfd.IOC(classes=list(sc.classes), mpc=sc.mpc, n_starts=2, seed=0, max_iter=200)
    fitted = ioc.fit(list(sc.train), nominal)
    if name == "corridor":
        noms = [nominal] * len(sc.test)
    else:
        noms = [scenarios.goal_scaled(nominal, g) for g in sc.test_goals]
    envs = sc.environments("test")
    learnt = lfd.plan_batch(noms, envs, fitted, sc.mpc)
    out = {
        "mse_r": metrics.mse_r(learnt, list(sc.test)),
        "mse_av": metrics.mse_av(noms, list(sc.test)),
        "pr": metrics.precision(learnt, noms, list(sc.test)),
        "time": ioc.report_.wall_time,
    }
    if not mismatch:
        true = lfd.plan_batch(noms, envs, sc.reward, sc.mpc)
        out["mse_true"] = metrics.mse_r(true, list(sc.test))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args(argv)
    geometry()
    print()
    print("scenario  seed  test MSE_R learnt/true  MSE_R [mm^2]  MSE_av [mm^2]  Pr per test demo [%]      "
          "mean Pr | mismatch: Pr per test demo, mean")  # fmt: skip
    for name in ("corridor", "sweep"):
        ratios, prs, mprs = [], [], []
        for seed in range(args.seeds):
            a = pipeline(name, seed, False)
            b = pipeline(name, seed, True)
            ratios.append(a["mse_r"] / a["mse_true"])
            prs.append(a["pr"].mean())
            mprs.append(b["pr"].mean())
            pr_a = np.array2string(a["pr"], precision=1, floatmode="fixed")
            pr_b = np.array2string(b["pr"], precision=1, floatmode="fixed")
            print(f"{name:9} {seed:4}  {ratios[-1]:21.3f}  {a['mse_r'] * 1e6:12.2f}  "
                  f"{a['mse_av'] * 1e6:13.2f}  {pr_a:26} {prs[-1]:6.1f} | {pr_b} {mprs[-1]:.1f}")  # fmt: skip
        ok = sum(r <= 1.05 for r in ratios)
        print(f"{name:9} all   ratio max {max(ratios):.3f}, {ok}/{len(ratios)} <= 1.05; "
              f"mean Pr min {min(prs):.1f}; mismatch mean Pr min {min(mprs):.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
