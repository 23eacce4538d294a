"""lfd against its peers, in one run: ``python benches/compare.py [section ...] [--quick]``.

Each ``benches/compare_<section>.py`` module provides ``run(quick: bool) -> list[dict]``; every row
has the keys ``task``, ``case``, ``lfd_s``, ``peer``, ``peer_s`` (median seconds) and optional
``note``. This driver runs the sections, prints one table with the ratio peer/lfd, and can write it
as JSON (``--json FILE``).

Run the peers single-threaded, as the README does (they are erratic with default threads on small
machines): ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benches/compare.py``. lfd uses
``RAYON_NUM_THREADS`` threads (set it to 1 for the one-thread comparison, 2 for the second column).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent


def median_time(fn, repeat: int = 7, number: int = 1) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls of ``fn()``, in seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    times.sort()
    return times[len(times) // 2]


def sections() -> list[str]:
    return sorted(p.stem[len("compare_"):] for p in HERE.glob("compare_*.py"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sections", nargs="*", help=f"sections to run (default all: {', '.join(sections())})")
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats (a smoke run)")
    ap.add_argument("--json", type=pathlib.Path, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    chosen = args.sections or sections()
    print(
        f"threads: RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'default')} "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'default')} "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'default')}"
    )
    rows = []
    for name in chosen:
        mod = importlib.import_module(f"compare_{name}")
        rows.extend(dict(section=name, **r) for r in mod.run(args.quick))
    header = f"{'section':8} {'task':28} {'case':26} {'lfd':>11} {'peer':22} {'peer time':>11} {'ratio':>8}"
    print(header)
    print("-" * len(header))
    for r in rows:
        ratio = r["peer_s"] / r["lfd_s"] if r.get("peer_s") and r["lfd_s"] > 0 else float("nan")
        r["ratio"] = ratio
        peer_s = f"{r['peer_s'] * 1e3:9.3f}ms" if r.get("peer_s") else "        -"
        print(
            f"{r['section']:8} {r['task']:28} {r['case']:26} {r['lfd_s'] * 1e3:9.3f}ms "
            f"{r.get('peer', '-'):22} {peer_s:>11} {ratio:7.1f}x"
            + (f"  {r['note']}" if r.get("note") else "")
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
