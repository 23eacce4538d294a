"""Regenerate the transcripts of docs/cli.md from real runs of the ``lfd`` command line.

Every block between ``<!-- transcript: NAME -->`` and ``<!-- end -->`` in docs/cli.md is replaced
by what the commands of ``TRANSCRIPTS[NAME]`` print (``$ lfd ...`` and its output, stdout and
stderr in the order printed), run in order in one scratch folder (later commands use the files
earlier ones wrote).
The block ``errors`` is the table of error messages, each from a run of its command line.

    python scripts/cli_transcripts.py [docs/cli.md]     # rewrites the file in place
    python scripts/cli_transcripts.py --check           # exit 1 if a transcript's text changed
                                                        # (besides timings)
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="100")

#: name: [(command line after "lfd", what to show)]; show: "all" (stdout and stderr as printed),
#: "stdout", "stderr", or a regular expression: the lines of the output it matches, "..." for the others.
TRANSCRIPTS = {
    "bare": [("", "all")],
    "demo": [("demo --no-figure", "stdout")],
    "demo-progress": [("demo --no-figure", "stderr")],
    "save-task": [
        ("demo --save-task corridor.json --no-figure --quiet", "^(task file|the same model)"),
        ("fit corridor.json -o model.json --components 4 --exclude-radius 0.03 --classes marker --quiet",
         "all"),
    ],
    "fit-csv": [("fit trials -o trials.json --exclude-radius 0.03 --walls 0.02 --quiet", "^(fitting|mpc)")],
    "reproduce": [
        ("fit demos.json -o auto.json --exclude-radius 0.03 --walls 0.02 --components auto --quiet",
         "^components"),
        ("reproduce auto.json --goal 0.26,0.01 --obstacle marker:0.12,0.004 --duration 2 -o path.csv", "all"),
        ("reproduce auto.json --goal 0.26,0.2 -o far.csv", "all"),
    ],
    "simulate": [
        ("simulate model.json --obstacle marker:0.13,-0.06 --velocity 0,0.05 --duration 2 -o run.csv", "all"),
    ],
}  # fmt: skip

#: The errors table: (problem, command line after "lfd"), each printing one line on stderr.
ERRORS = [
    ("missing file", "fit nope.json -o m.json"),
    ("bad JSON", "fit bad.json -o m.json"),
    ("not a task file", "fit other.json -o m.json"),
    ("bad walls in a task file", "fit walls.json -o m.json"),
    ("bad CSV cell", "fit badcsv -o m.json"),
    ("no CSV demos", "fit empty -o m.json"),
    ("wrong shapes", "fit shapes.json -o m.json"),
    ("missing model", "reproduce nope.json"),
    ("not a model file", "reproduce other.json"),
    ("model of a future version", "reproduce future.json"),
    ("unknown class", "reproduce model.json --obstacle cup:0.1,0"),
    ("bad point", "reproduce model.json --start a,b"),
    ("a point of the wrong dimension", "reproduce model.json --goal 0.1,0.2,0.3"),
    ("bad arguments", "fit demos.json -o m.json --components x"),
    ("bad duration", "reproduce model.json --duration 0"),
    ("unknown command", "bake"),
]


_RUNS: dict = {}


def lfd(args: str, cwd: str, merged: bool = False) -> subprocess.CompletedProcess:
    """One run of ``lfd ARGS`` in ``cwd`` (``merged``: stderr into stdout, in the order printed; a
    command line shown twice, e.g. its stdout and its stderr, runs once)."""
    if (args, merged) not in _RUNS:
        cmd = [sys.executable, "-m", "lfd.cli", *args.split()]
        err = subprocess.STDOUT if merged else subprocess.PIPE
        _RUNS[args, merged] = subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=err, text=True,
                                             env=ENV, timeout=600)  # fmt: skip
    return _RUNS[args, merged]


def files(folder: str) -> None:
    """The inputs of the transcripts: the corridor's demos (JSON, CSV folder) and bad files."""
    from lfd import io
    from lfd.paper import scenarios

    sc = scenarios.corridor(0)
    io.save_demos(os.path.join(folder, "demos.json"), sc.train)
    for name, demos in (("trials", sc.train), ("badcsv", sc.train[:2])):
        os.mkdir(os.path.join(folder, name))
        for i, d in enumerate(demos):
            rows = [f"{0.01 * k!r},{x!r},{y!r}" for k, (x, y) in enumerate(d.points.tolist())]
            with open(os.path.join(folder, name, f"trial{i + 1:02d}.csv"), "w") as f:
                f.write("\n".join(["t,x,y", *rows]) + "\n")
    with open(os.path.join(folder, "trials", "obstacles.csv"), "w") as f:
        rows = [f"trial{i + 1:02d},{o.cls},{float(o.position[0])!r},{float(o.position[1])!r}"
                for i, d in enumerate(sc.train) for o in d.obstacles]  # fmt: skip
        f.write("\n".join(["demo,class,x,y", *rows]) + "\n")
    bad = os.path.join(folder, "badcsv", "trial02.csv")
    lines = open(bad).read().splitlines()
    lines[6] = lines[6].rsplit(",", 1)[0] + ",abc"
    open(bad, "w").write("\n".join(lines) + "\n")
    os.mkdir(os.path.join(folder, "empty"))
    text = {
        "bad.json": '{"format": "lfd-demos", "version": 1, "demos": [\n',
        "other.json": json.dumps({"hello": 1}),
        "shapes.json": json.dumps({"format": "lfd-demos", "version": 1, "demos": [{"points": [1.0, 2.0]}]}),
        "walls.json": json.dumps({"format": "lfd-demos", "version": 2, "mpc": {"d_bounds": [[0.02], [-0.02]]},
                                  "demos": [{"points": np.zeros((3, 2)).tolist()}]}),
    }  # fmt: skip
    for name, t in text.items():
        with open(os.path.join(folder, name), "w") as f:
            f.write(t)


def transcript(steps, folder: str) -> str:
    out = []
    for args, show in steps:
        res = lfd(args, folder, merged=show not in ("stdout", "stderr"))
        if res.returncode != 0:
            raise SystemExit(f"lfd {args}: exit {res.returncode}\n{res.stdout}{res.stderr}")
        text = res.stderr if show == "stderr" else res.stdout
        lines = text.splitlines()
        if show not in ("all", "stdout", "stderr"):
            kept = [ln if re.search(show, ln) else "..." for ln in lines]
            lines = [ln for i, ln in enumerate(kept) if ln != "..." or i == 0 or kept[i - 1] != "..."]
        out += ([f"$ lfd {args}".rstrip()] if show != "stderr" else []) + lines
        if args.endswith("-o path.csv"):  # what the file starts with
            head = open(os.path.join(folder, "path.csv")).read().splitlines()[:2]
            out += ["$ head -2 path.csv", head[0], ",".join(head[1].split(",")[:5]) + ",..."]
    return "\n".join(out)


def errors(folder: str) -> str:
    rows = ["| problem | command | message (as printed) | status |", "|---|---|---|---|"]
    for problem, args in ERRORS:
        res = lfd(args, folder)
        lines = res.stderr.strip().splitlines()
        if res.returncode == 0 or len(lines) != 1:
            raise SystemExit(f"lfd {args}: expected one error line, got exit {res.returncode}:\n{res.stderr}")
        message = lines[0].replace("|", "\\|")
        rows.append(f"| {problem} | `lfd {args}` | ``{message}`` | {res.returncode} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    check = "--check" in argv
    path = next((a for a in argv if not a.startswith("--")), os.path.join(ROOT, "docs", "cli.md"))
    doc = open(path).read()
    with tempfile.TemporaryDirectory() as folder:
        files(folder)
        lfd("fit demos.json -o model.json --exclude-radius 0.03 --walls 0.02 --quiet", folder)
        data = json.load(open(os.path.join(folder, "model.json")))
        data["version"] = 99
        json.dump(data, open(os.path.join(folder, "future.json"), "w"))

        def block(m):
            name = m.group(1)
            if name == "errors":
                return f"<!-- transcript: {name} -->\n{errors(folder)}\n<!-- end -->"
            body = "```text\n" + transcript(TRANSCRIPTS[name], folder) + "\n```"
            return f"<!-- transcript: {name} -->\n{body}\n<!-- end -->"

        new = re.sub(r"<!-- transcript: (\S+) -->\n(?:(?!<!-- end -->)[^\n]*\n)*<!-- end -->", block, doc)
    if check:
        timing = re.compile(r"[0-9.]+ s\b")
        return int(timing.sub("", new) != timing.sub("", doc))
    open(path, "w").write(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
