"""The Python layer's exception contract (issue 10): exact types, the argument or file named.

Each test is a regression test of a defect the reliability audit found: silent coercion of complex
and string arrays, OverflowError for large ints, RecursionError for deeply nested JSON, lazy
``.npz`` reads escaping the loader's error handling, messages that named nothing.
"""

import json
import zipfile

import numpy as np
import pytest

import lfd
from lfd import _check
from lfd.cli import main
from lfd.io import load_demos, save_demos

X = np.random.default_rng(0).normal(size=(50, 2))
PATH = np.column_stack([np.linspace(0, 1, 30), np.sin(np.linspace(0, 3, 30))])


@pytest.fixture(scope="module")
def gmm():
    return lfd.GaussianMixture(2, seed=0).fit(X)


@pytest.fixture(scope="module")
def dmp():
    return lfd.DMP(n_basis=10).fit(PATH, dt=0.01)


@pytest.fixture(scope="module")
def model_json():
    sc = lfd.paper.scenarios.corridor(seed=0)
    return lfd.TaskModel(mpc=sc.mpc, max_iter=2, exclude_radius=0.04).fit(sc.train).to_json()


# ---- arrays: no silent coercion -----------------------------------------------------------------


@pytest.mark.parametrize(
    "bad, what",
    [(X + 1j, "complex"), (X.astype(str), "dtype <U"), (X.astype(bytes), "dtype |S"),
     (X.astype(object).tolist() + [["a", 1.0]], "")],
)  # fmt: skip
def test_gmm_fit_rejects_non_real_arrays_with_type_error(bad, what):
    with pytest.raises(TypeError, match=f"`X`.*{what}"):
        lfd.GaussianMixture(2).fit(bad)


def test_every_array_argument_rejects_complex_input(gmm, dmp):
    reward = lfd.Reward([200.0, 200.0], {"cup": [400.0, 400.0]})
    calls = {
        "X": lambda: gmm.predict_proba(X[:3] + 0j),
        "X_in": lambda: gmm.regress(np.array([0.1 + 1j])),
        "path": lambda: lfd.DMP(n_basis=5).fit(PATH + 1j, dt=0.01),
        "goal": lambda: dmp.rollout(goal=[1.0 + 1j, 0.0]),
        "s": lambda: dmp.forcing([0.5j]),
        "points": lambda: lfd.Demo(PATH + 1j),
        "position": lambda: lfd.Obstacle([0.1 + 1j, 0.0], "cup"),
        "nominal": lambda: lfd.plan(PATH + 1j, [], reward),
        "Q": lambda: lfd.Reward([1.0 + 1j, 1.0]),
        "theta": lambda: lfd.Reward.from_theta(np.zeros(4) + 1j, ["cup"]),
    }
    for name, call in calls.items():
        with pytest.raises(TypeError, match=f"`{name}` must be real"):
            call()


def test_string_arrays_are_not_parsed_as_numbers(dmp):
    with pytest.raises(TypeError, match="`start`"):
        dmp.rollout(start=["0.0", "0.0"])
    with pytest.raises(TypeError, match="`points`"):
        lfd.Demo("0.1")
    with pytest.raises(TypeError, match="`weights`"):
        lfd.GaussianMixture.from_parameters(["1"], [[0.0]], [[1.0]])


def test_ragged_or_object_position_names_the_argument():
    with pytest.raises(TypeError, match="`position`"):
        lfd.Obstacle(np.array([0.1, [1.0]], dtype=object), "cup")
    with pytest.raises(ValueError, match="`position`"):
        lfd.Obstacle([0.1, [1.0]], "cup")
    with pytest.raises(TypeError, match="`position`"):
        lfd.Obstacle([None, 0.0], "cup")


def test_object_arrays_of_numbers_are_read_exactly():
    # ints beyond int64 make numpy build an object array; they are still numbers
    a = _check.array("x", [2**70, 1])
    assert a.dtype == np.float64 and a.tolist() == [float(2**70), 1.0]
    with pytest.raises(ValueError, match="`x`.*too large"):
        _check.array("x", [10**400])
    assert _check.array("x", [[True, False]]).tolist() == [[1.0, 0.0]]


# ---- integers: bool rejected, 64-bit range enforced as ValueError ------------------------------


_X20 = np.random.default_rng(0).normal(size=(20, 2))


@pytest.mark.parametrize("big", [2**63, 2**64, 10**30])
def test_huge_ints_are_value_errors_naming_the_argument(gmm, dmp, big):
    sc_demos = [lfd.Demo(PATH), lfd.Demo(PATH + 0.01)]
    calls = {
        "max_iter": lambda: lfd.GaussianMixture(2, max_iter=big).fit(_X20),
        "n_components": lambda: lfd.GaussianMixture(big).fit(_X20),
        "n_basis": lambda: lfd.DMP(n_basis=big).fit(PATH, dt=0.01),
        "n_steps": lambda: dmp.rollout(n_steps=big),
        "n_samples": lambda: lfd.nominal_path(sc_demos, n_samples=big),
        "horizon": lambda: lfd.MPC(horizon=big)._params(),  # checked at first use
        "n_threads": lambda: lfd.GaussianMixture(2, n_threads=big).fit(_X20),
    }
    for name, call in calls.items():
        with pytest.raises(ValueError, match=f"`{name}` must be <="):
            call()
    with pytest.raises(ValueError, match="`n_samples`"):
        gmm.sample(big)


def test_seeds_take_the_unsigned_64_bit_range(gmm):
    a, _ = gmm.sample(3, seed=2**64 - 1)
    b, _ = gmm.sample(3, seed=2**64 - 1)
    np.testing.assert_array_equal(a, b)
    for call in (lambda: gmm.sample(3, seed=2**64), lambda: lfd.TaskModel(seed=2**64).fit([]),
                 lambda: lfd.IOC(["cup"], seed=-1).fit([], None)):  # fmt: skip
        with pytest.raises(ValueError, match="`seed`"):
            call()


def test_bools_are_not_ints():
    for call, name in (
        (lambda: lfd.GaussianMixture(True).fit(_X20), "n_components"),
        (lambda: lfd.DMP(n_basis=True).fit(PATH, dt=0.01), "n_basis"),
        (lambda: lfd.MPC(horizon=True)._params(), "horizon"),
        (lambda: lfd.TaskModel(n_starts=True).fit([]), "n_starts"),  # settings before demos
        (lambda: lfd.IOC(["cup"], max_iter=np.bool_(True)).fit([], None), "max_iter"),
    ):
        with pytest.raises(TypeError, match=f"`{name}` must be an int"):
            call()


def test_cli_integer_arguments_beyond_64_bits_are_usage_errors(capsys):
    assert main(["demo", "sweep", "--seed", str(2**64), "--no-figure"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lfd: error: argument --seed:") and err.count("\n") == 1, err
    assert main(["fit", "x.json", "-o", "y.json", "--horizon", str(10**20)]) == 2
    assert "argument --horizon" in capsys.readouterr().err


# ---- numbers out of range: no inf / NaN out of the Python layer ---------------------------------


def test_phase_overflow_is_a_value_error(dmp):
    with pytest.raises(ValueError, match="`t` / `duration`.*overflows"):
        dmp.phase([-1.0], duration=1e-300)
    np.testing.assert_allclose(dmp.phase([0.0, dmp.duration_]), [1.0, 0.01], rtol=1e-12)


def test_reproduce_batch_checks_points_even_for_an_empty_batch(model_json):
    m = lfd.TaskModel.from_json(model_json)
    with pytest.raises(ValueError, match="`starts` contains NaN or infinite"):
        m.reproduce_batch([np.inf, 0.0], np.zeros((0, 2)), [])
    assert m.reproduce_batch(m.start_, np.zeros((0, 2)), []) == []


def test_not_fitted_is_a_value_error_an_attribute_error_and_a_runtime_error():
    for call in (lambda: lfd.DMP().rollout(), lambda: lfd.GaussianMixture(2).predict(X),
                 lambda: lfd.TaskModel().reproduce()):  # fmt: skip
        with pytest.raises(lfd.NotFittedError, match="not fitted"):
            call()
    assert issubclass(lfd.NotFittedError, ValueError) and issubclass(lfd.NotFittedError, RuntimeError)
    assert issubclass(lfd.NotFittedError, AttributeError)


# ---- files --------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, '{"a":' * 50_000 + "1" + "}" * 50_000])
def test_deeply_nested_model_json_is_a_value_error(tmp_path, text):
    with pytest.raises(ValueError, match="nested too deeply"):
        lfd.TaskModel.from_json(text)
    p = tmp_path / "deep.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=f"{p.name}: .*nested too deeply"):
        lfd.TaskModel.load(p)
    with pytest.raises(ValueError, match=f"{p.name}: not valid JSON .*nested too deeply"):
        load_demos(p)


def test_cli_prints_one_line_for_a_deeply_nested_file(tmp_path, capsys):
    p = tmp_path / "deep.json"
    p.write_text("[" * 100_000 + "]" * 100_000)
    for argv in (["fit", str(p), "-o", str(tmp_path / "m.json")], ["reproduce", str(p)]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.startswith("lfd: error: ") and "deep.json" in err and err.count("\n") == 1, err


def _task(demos_field):
    return {"format": "lfd-demos", "version": 1, "demos": demos_field}


@pytest.mark.parametrize(
    "demos_field, field",
    [([{"points": [[0, 0], [1, 1]], "obstacles": 1e308}], "'obstacles'"),
     ([{"points": 1e308}], "'points'"),
     ([{"points": [[0, 0], [1, 1]], "obstacles": [{"class": 3, "position": [0, 0]}]}], "obstacle 0: `cls`"),
     ([{"points": [[0, 0], ["x", 1]]}], "`points`"),
     ([{"points": [[0, 0], [1e400, 1]]}], "`points` contains NaN or infinite")],
)  # fmt: skip
def test_task_file_wrong_types_name_the_file_and_the_field(tmp_path, demos_field, field):
    p = tmp_path / "task.json"
    p.write_text(json.dumps(_task(demos_field)))
    with pytest.raises(ValueError, match=f"task.json: demo 0.*{field}"):
        load_demos(p)


def test_task_file_not_utf8_or_with_huge_literals_names_the_file(tmp_path):
    p = tmp_path / "task.json"
    p.write_bytes(json.dumps(_task([{"points": [[0, 0], [1, 1]]}])).encode().replace(b"[0, 0]", b"[\xff, 0]"))
    with pytest.raises(ValueError, match="task.json: not a task file: not UTF-8"):
        load_demos(p)
    p.write_text('{"format": "lfd-demos", "version": 1, "demos": [{"points": [[' + "9" * 5000 + ", 0]]}]}")
    with pytest.raises(ValueError, match="task.json: not valid JSON"):
        load_demos(p)


def _npz_bytes(tmp_path):
    rng = np.random.default_rng(1)
    demos = [lfd.Demo(rng.normal(size=(40, 2)), [lfd.Obstacle([0.1, 0.2], "cup")]) for _ in range(2)]
    p = tmp_path / "ok.npz"
    save_demos(p, demos)
    return p.read_bytes()


def test_truncated_npz_is_a_value_error_naming_the_file(tmp_path):
    data = _npz_bytes(tmp_path)
    p = tmp_path / "bad.npz"
    for cut in range(0, len(data), max(1, len(data) // 40)):
        p.write_bytes(data[:cut])
        with pytest.raises(ValueError, match="bad.npz: "):
            load_demos(p)


def test_bit_flipped_npz_loads_or_is_a_value_error_naming_the_file(tmp_path):
    data = _npz_bytes(tmp_path)
    good = load_demos(tmp_path / "ok.npz")
    p = tmp_path / "bad.npz"
    rng = np.random.default_rng(2)
    failures = 0
    for pos in rng.choice(len(data), size=60, replace=False):
        flipped = bytearray(data)
        flipped[pos] ^= 1 << int(rng.integers(8))
        p.write_bytes(bytes(flipped))
        try:
            back = load_demos(p)
        except ValueError as e:
            assert "bad.npz: " in str(e)
            failures += 1
            continue
        # a flip the archive does not detect (e.g. in a file name's padding) leaves the data intact:
        # zip's CRC-32 guards every array's bytes
        for a, b in zip(good, back):
            np.testing.assert_array_equal(a.points, b.points)
    assert failures > 0


def test_npz_member_read_errors_are_caught(tmp_path):
    # a readable zip whose member is not an .npy array: the failure is in the lazy read
    p = tmp_path / "member.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("points_0.npy", b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match="member.npz: not a readable .npz archive"):
        load_demos(p)
    q = tmp_path / "single.npz"
    with open(q, "wb") as f:
        np.save(f, PATH)
    with pytest.raises(ValueError, match="single.npz: .*single .npy array"):
        load_demos(q)


def test_model_files_python_section_is_migrated_and_its_settings_ignored(model_json):
    # files of older lfd kept a second copy of the settings in a "python" section: `params` is
    # the one source (lfd_core::io migrates the rest of the section)
    d = json.loads(model_json)
    assert "python" not in d
    want = lfd.TaskModel.from_json(model_json).get_params(deep=False)
    d["python"] = {"mpc": {"horizon": 3}, "dmp": lfd.DMP(n_basis=7).to_dict(), "max_iter": 9}
    m = lfd.TaskModel.from_json(json.dumps(d))
    got = m.get_params(deep=False)
    assert got["dmp"] is None and got["mpc"].horizon == 10
    assert {**got, "mpc": got["mpc"].to_dict()} == {**want, "mpc": want["mpc"].to_dict()}
    assert m.max_iter == 2 and m.exclude_radius == 0.04


@pytest.mark.parametrize(
    "key, value",
    [("python", 1e308), ("python", []), ("python", {"pose": 1}), ("nominal", 1e308), ("params", "x")],
)
def test_model_file_wrong_types_are_value_errors(tmp_path, model_json, key, value):
    d = json.loads(model_json)
    d[key] = value
    p = tmp_path / "m.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="m.json: "):
        lfd.TaskModel.load(p)


@pytest.mark.parametrize(
    "section, key, value, needle",
    [("mpc", "horizon", 0, "`horizon`"), ("mpc", "tol", -1.0, "`tol`"),
     ("mpc", "d_bounds", [[0.02], [-0.02]], "`d_bounds`"), ("mpc", "dynamics", {"Lag": 1.0}, "`lag`"),
     ("mpc", "max_iter", 0, "`max_iter`"), (None, "n_components", 0, "`n_components`"),
     ("fitted dmp", "n_basis", 0, "`n_basis`")],
)  # fmt: skip
@pytest.mark.parametrize("with_python_section", [True, False])
def test_model_file_params_are_validated_on_load(tmp_path, capsys, model_json, section, key, value, needle,
                                                 with_python_section):  # fmt: skip
    # these settings made the planner panic (horizon 0, tol < 0, d_min > d_max) when a model file
    # was edited: loading now builds them through the same checks as the constructors
    d = json.loads(model_json)
    if section == "fitted dmp":  # the model's DMP (the settings' dmp is null: chosen at fit time)
        d["dmp"]["params"][key] = value
    else:
        (d["params"] if section is None else d["params"][section])[key] = value
    if with_python_section:  # an older file's second copy of the settings (ignored)
        d["python"] = {"n_components": 5}
    p = tmp_path / "edited.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=f"edited.json: model format: .*{needle}"):
        lfd.TaskModel.load(p)
    assert main(["reproduce", str(p)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lfd: error: ") and err.count("\n") == 1 and needle in err, err


def test_core_nominal_path_copies_contiguous_and_strided_demos_alike():
    # the binding copies C-contiguous demos inside the interruptible call (GIL released, Ctrl-C
    # polled) and others with the GIL held: the same points, the same path, bit for bit
    t = np.linspace(0, 1, 300)
    demos = [np.column_stack([t, np.sin(3 * t) + 0.02 * k]) for k in range(3)]
    params = lfd._core.NominalParams(3, exclude_radius=0.0, seed=0, n_samples=None, n_threads=None)
    c = lfd._core.nominal_path([np.ascontiguousarray(d) for d in demos], [[], [], []], params)
    f = lfd._core.nominal_path([np.asfortranarray(d) for d in demos], [[], [], []], params)
    assert not np.asfortranarray(demos[0]).flags.c_contiguous
    np.testing.assert_array_equal(c.mean, f.mean)
    np.testing.assert_array_equal(c.cov, f.cov)
    ref = lfd.nominal_path(demos, n_components=3)
    np.testing.assert_array_equal(c.mean, ref[0])
    # Fortran-ordered arrays were read as if their (column-major) buffer were rows
    X = np.random.default_rng(0).normal(size=(60, 3))
    params_g = lfd._core.GmmParams(2)
    np.testing.assert_array_equal(params_g.fit(np.asfortranarray(X)).mixture.means,
                                  params_g.fit(X).mixture.means)
    # an empty demo is still refused by the core, naming `demos`
    with pytest.raises(ValueError, match="demos"):
        lfd._core.nominal_path([np.zeros((0, 2))], [[]], params)


@pytest.mark.parametrize("key, value", [("max_iter", None), ("horizon", "10"), ("tol", [1e-6])])
def test_model_file_python_mpc_section_of_the_wrong_type_is_ignored(tmp_path, model_json, key, value):
    # found by the long fuzz profile: a null `python.mpc.max_iter` escaped as TypeError; the
    # section's settings are now an older file's copy that the core drops (`params` is the one source)
    d = json.loads(model_json)
    d["python"] = {"mpc": {key: value}}
    p = tmp_path / "model.json"
    p.write_text(json.dumps(d))
    assert lfd.TaskModel.load(p).mpc == lfd.TaskModel.from_json(model_json).mpc


@pytest.mark.parametrize("kind", ["guard", "run", "interruptible"])
def test_a_panic_in_the_core_is_raised_as_lfd_error(kind):
    # issue 10: the last line of defence. Every binding helper (`guard` for light calls, `run` and
    # `run_interruptible` for long ones) catches a panic and raises lfd.LfdError, an Exception
    # (pyo3's PanicException is a BaseException that `except Exception` misses), with its message.
    with pytest.raises(lfd.LfdError, match=f"internal error in lfd's core .*deliberate test panic in "
                                           f"{'run_interruptible' if kind == 'interruptible' else kind}"):
        lfd._core._panic_for_test(kind)
    try:
        lfd._core._panic_for_test(kind)
    except Exception as e:  # noqa: BLE001 - the point: an ordinary `except Exception` catches it
        assert type(e) is lfd._core.LfdError and issubclass(lfd.LfdError, Exception)
    else:
        raise AssertionError("no exception")
    # the module still works after the panic
    assert lfd._core.resample(np.array([[0.0, 0.0], [1.0, 2.0]]), 3)[1].tolist() == [0.5, 1.0]
    with pytest.raises(ValueError, match="kind"):
        lfd._core._panic_for_test("nope")
