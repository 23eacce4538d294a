"""Model and task files mutated (truncation, bit flips, wrong types, deep nesting, huge values), and
the command line fed generated arguments: ValueError naming the file, or success; never a traceback."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

import lfd
from lfd.cli import main

from ._fuzz import call, check, examples

NOM = np.column_stack([np.linspace(0, 0.26, 20), 0.006 * np.sin(np.linspace(0, np.pi, 20))])
OBS = [lfd.Obstacle(NOM[10] + [0.0, 0.004], "marker")]
REWARD = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3]})
_base = lfd.plan(NOM, OBS, REWARD, lfd.MPC(horizon=5)).path
_rng = np.random.default_rng(0)
DEMOS = [lfd.Demo(_base + _rng.normal(0, 1e-3, _base.shape), OBS) for _ in range(2)]
MODEL = lfd.TaskModel(max_iter=2, mpc=lfd.MPC(horizon=5)).fit(DEMOS)
MODEL_JSON = MODEL.to_json()
TASK_JSON = json.dumps(
    {
        "format": "lfd-demos",
        "version": 2,
        "mpc": {"horizon": 5, "lag": 0.5, "u_max": None, "d_bounds": [[-0.02], [0.02]]},  # the walls
        "demos": [
            {
                "points": d.points.tolist(),
                "obstacles": [{"class": "marker", "position": OBS[0].position.tolist()}],
            }
            for d in DEMOS
        ],
    }
)

ODD_VALUES = [
    None,
    True,
    0,
    -1,
    2**63,
    2**64,
    1e308,
    -1e308,
    1e-320,
    "x",
    "",
    [],
    {},
    [[]],
    [1e308] * 3,
    {"Lag": 1.0},
    [[0.02], [-0.02]],
    "NaN",
]


def _with(path, value) -> bytes:
    return json.dumps(_set(json.loads(MODEL_JSON), path, value)).encode()


def _paths(doc, prefix=()):
    """Every (path of keys/indices) in a JSON document, lists sampled to keep it small."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i in sorted({0, len(doc) // 2, len(doc) - 1}) if doc else ():
            out += _paths(doc[i], prefix + (i,))
    return out


MODEL_PATHS = _paths(json.loads(MODEL_JSON))
TASK_PATHS = _paths(json.loads(TASK_JSON))


def _set(doc, path, value):
    if not path:
        return value
    cur = doc
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    return doc


@st.composite
def mutated(draw, text: str, paths):
    kind = draw(st.sampled_from(["truncate", "flip", "value", "nest", "delete"]))
    if kind == "truncate":
        return text[: draw(st.integers(0, len(text) - 1))].encode()
    if kind == "flip":
        data = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(data)
    doc = json.loads(text)
    path = draw(st.sampled_from(paths))
    if kind == "delete" and path:
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        del parent[path[-1]]
        return json.dumps(doc).encode()
    if kind == "nest":
        depth = draw(st.sampled_from([10, 200, 2000, 100_000]))
        value = json.loads("[" * min(depth, 500) + "]" * min(depth, 500)) if depth <= 500 else None
        if value is None:  # too deep for json.dumps: splice the text
            s = json.dumps(_set(doc, path, "@@"))
            return s.replace('"@@"', "[" * depth + "]" * depth).encode()
        return json.dumps(_set(doc, path, value)).encode()
    return json.dumps(_set(doc, path, draw(st.sampled_from(ODD_VALUES)))).encode()


@examples(100)
@given(data=mutated(MODEL_JSON, MODEL_PATHS))
def test_mutated_model_files_load_or_raise_value_error(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("m") / "model.json"
    p.write_bytes(data)
    ok, r = call(lfd.TaskModel.load, p)
    if not ok:
        assert isinstance(r, ValueError) and "model.json" in str(r), repr(r)


@examples(100)
@given(data=mutated(MODEL_JSON, MODEL_PATHS))
@example(data=_with(("params", "mpc", "horizon"), 0))
@example(data=_with(("params", "mpc", "tol"), -1.0))
@example(data=_with(("params", "mpc", "d_bounds"), [[0.02], [-0.02]]))
def test_mutated_model_files_that_load_plan_or_raise(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("m") / "model.json"
    p.write_bytes(data)
    ok, m = call(lfd.TaskModel.load, p)
    if ok:
        check(m.reproduce, obstacles=OBS)


@examples(100)
@given(data=mutated(TASK_JSON, TASK_PATHS))
def test_mutated_task_files_load_or_raise_value_error(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("t") / "task.json"
    p.write_bytes(data)
    ok, r = call(lfd.io.load_task, p)
    if not ok:
        assert isinstance(r, ValueError) and "task.json" in str(r), repr(r)
    else:
        assert all(np.all(np.isfinite(d.points)) for d in r.demos)
        assert r.mpc is None or isinstance(r.mpc.to_dict(), dict)  # settings checked when read


def _npz_bytes(tmp):
    p = tmp / "ok.npz"
    lfd.io.save_demos(p, DEMOS, mpc=lfd.MPC(horizon=5, d_bounds=(-0.02, 0.02)))
    return p.read_bytes()


@examples(100)
@given(
    cut=st.integers(0, 10**6), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)), max_size=4)
)
def test_mutated_npz_files_load_or_raise_value_error(tmp_path_factory, cut, flips):
    tmp = tmp_path_factory.mktemp("z")
    data = bytearray(_npz_bytes(tmp))
    for i, b in flips:
        data[i % len(data)] ^= 1 << b
    if cut % 3 == 0:
        data = data[: cut % len(data)]
    p = tmp / "task.npz"
    p.write_bytes(bytes(data))
    ok, r = call(lfd.io.load_demos, p)
    if not ok:
        assert isinstance(r, ValueError) and "task.npz" in str(r), repr(r)


def _csv_text() -> str:
    t = np.cumsum(0.01 + 0.005 * _rng.uniform(size=len(_base)))
    a = np.linspace(0.0, 1.0, len(_base))
    rows = [
        f"{ti!r},{p[0]!r},{p[1]!r},{np.cos(ai / 2)!r},0.0,0.0,{np.sin(ai / 2)!r},open"
        for ti, p, ai in zip(t.tolist(), _base.tolist(), a.tolist())
    ]
    return "\n".join(["t,x,y,qw,qx,qy,qz,gripper", *rows]) + "\n"


CSV_TEXT = _csv_text()
CSV_TOKENS = ["", "x", "nan", "-inf", "1e999", "0", "-1", "1e308", '"', "\x00", ",", "\n", "t", "X"]


@st.composite
def mutated_csv(draw):
    kind = draw(st.sampled_from(["truncate", "flip", "cell", "line"]))
    if kind == "truncate":
        return CSV_TEXT[: draw(st.integers(0, len(CSV_TEXT) - 1))].encode()
    if kind == "flip":
        data = bytearray(CSV_TEXT.encode())
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(data)
    lines = CSV_TEXT.splitlines()
    k = draw(st.integers(0, len(lines) - 1))
    if kind == "line":
        del lines[k]
    else:
        cells = lines[k].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(CSV_TOKENS))
        lines[k] = ",".join(cells)
    return ("\n".join(lines) + "\n").encode()


@examples(100)
@given(data=mutated_csv())
def test_mutated_csv_demos_load_or_raise_value_error(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("csv")
    (folder / "trial.csv").write_bytes(data)
    ok, r = call(lfd.io.load_demos, folder)
    if not ok:
        assert isinstance(r, ValueError) and "trial.csv" in str(r), repr(r)
    else:
        (d,) = r
        assert np.all(np.isfinite(d.points)) and d.points.shape[1] == 2
        if d.orientations is not None:
            assert np.abs(np.linalg.norm(d.orientations, axis=1) - 1).max() < 1e-12


# ---- the command line -----------------------------------------------------------------------------

TOKENS = [
    "0",
    "1",
    "-1",
    "0.1,0.0",
    "-0.1,0.2",
    "nan,0",
    "inf,1",
    "1e308,1e308",
    "marker:0.1,0.004",
    "cup:0,0",
    ":0,0",
    "marker:",
    "x",
    "",
    "18446744073709551616",
    "99999999999999999999999",
    "1e999",
    "--traceback",
]


@st.composite
def argvs(draw, model_path: str, task_path: str):
    cmd = draw(st.sampled_from(["reproduce", "fit", "plot", "demo", "bogus"]))
    if cmd == "reproduce":
        argv = ["reproduce", model_path]
        for opt in draw(st.lists(st.sampled_from(["--start", "--goal", "--obstacle"]), max_size=3)):
            argv += [opt, draw(st.sampled_from(TOKENS))]
        return argv + ["-o", "-"]
    if cmd == "fit":
        argv = ["fit", task_path, "-o", model_path + ".out.json", "--quiet", "--max-iter", "1"]
        for opt in draw(
            st.lists(
                st.sampled_from(
                    [
                        "--components",
                        "--samples",
                        "--horizon",
                        "--seed",
                        "--threads",
                        "--starts",
                        "--exclude-radius",
                        "--lag",
                        "--walls",
                        "--u-max",
                        "--d-bounds",
                        "--classes",
                    ]
                ),
                max_size=3,
            )
        ):
            argv += [opt, draw(st.sampled_from(TOKENS))]
        if "--starts" in argv:
            i = argv.index("--starts") + 1
            argv[i] = argv[i] if argv[i] in ("0", "-1", "x", "") else "1"  # keep fits short
        return argv
    if cmd == "demo":  # only argument errors here (a real demo run takes seconds)
        return [
            "demo",
            draw(st.sampled_from(["corridor", "sweep", "nope"])),
            "--seed",
            draw(st.sampled_from(["-1", "x", "18446744073709551616", "1e3"])),
        ]
    return [cmd] + draw(st.lists(st.sampled_from(TOKENS), max_size=3))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "model.json").write_text(MODEL_JSON)
    (tmp / "task.json").write_text(TASK_JSON)
    return str(tmp / "model.json"), str(tmp / "task.json")


@examples(60)
@given(data=st.data())
def test_cli_never_shows_a_traceback(files, data):
    argv = data.draw(argvs(*files))
    argv = [a for a in argv if a != "--traceback"]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        ok, code = call(main, argv)
    assert ok, code
    assert code in (0, 1, 2), (argv, code)
    text = err.getvalue()
    if code:
        last = text.strip().splitlines()[-1]
        assert last.startswith("lfd: error: ") and "unexpected" not in last and "internal" not in last, (
            argv,
            text,
        )
        assert "Traceback" not in text
