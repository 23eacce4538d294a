"""Model files of format version 1, written by an lfd before the redesign (issue 11), still load
and plan the same paths."""

import json
import pathlib

import numpy as np

import lfd

DATA = pathlib.Path(__file__).parent / "data"


def _demos():
    """The demos the fixture model was fitted on (tests/data/task_model_v1.json)."""
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, 40)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    return [
        lfd.Demo(
            base + 0.0005 * rng.normal(size=base.shape), [lfd.Obstacle([0.06 + 0.04 * i, 0.002], "marker")]
        )
        for i in range(3)
    ]


def test_a_version_1_file_loads_and_plans_as_when_it_was_written():
    ref = np.load(DATA / "task_model_v1_reproduce.npz")
    data = json.loads((DATA / "task_model_v1.json").read_text())
    assert data["format"] == "lfd-task-model" and data["version"] == 1
    m = lfd.TaskModel.load(DATA / "task_model_v1.json", classes=["marker"])
    assert m.n_components == 3 and m.max_iter == 3 and m.exclude_radius == 0.01 and m.mpc.horizon == 6
    assert m.refine_rounds == 0  # written before the refinement: fitted (and refitted) without it
    np.testing.assert_array_equal(m.nominal_, ref["nominal"])
    np.testing.assert_array_equal(m.reward_.theta, ref["theta"])
    path = m.reproduce(goal=ref["goal"], obstacles=[lfd.Obstacle(ref["obstacle"], "marker")])
    _assert_plans_as_written(path, ref)
    # the demos' plans move in their tails by the terminal term too (below 1e-13 m)
    np.testing.assert_allclose(m.score(_demos())["mse_r"], ref["score_mse_r"], rtol=1e-9, atol=0)


def _assert_plans_as_written(path, ref):
    """The path as the file's lfd planned it: within a few ulp (the DMP's exponential is the
    kernels' one since issue 11, the same algorithm evaluated in another order, so single samples
    differ in the last bit, 2.8e-17 m at most), except in the last fifth, where the MPC's terminal
    term (issue 23) pulls the plan's residual offsets (up to 7.7e-15 m when the file was written)
    to the goal."""
    tail = int(np.ceil(0.8 * (len(path) - 1)))
    np.testing.assert_allclose(path[:tail], ref["path"][:tail], rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(path[tail:], ref["path"][tail:], rtol=0, atol=1e-14)
    assert np.linalg.norm(path[-1] - ref["goal"]) <= np.linalg.norm(ref["path"][-1] - ref["goal"])


def test_a_version_1_file_refits_to_the_same_model():
    """The file's settings, refitted on the same demos, give the file's model (same maths; the
    MPC's terminal term, issue 23, moves the plans' tails by less than 1e-13 m, and theta by
    3.5e-12 relative)."""
    m = lfd.TaskModel.load(DATA / "task_model_v1.json")
    again = lfd.TaskModel(**m.get_params(deep=False)).fit(_demos())
    np.testing.assert_array_equal(again.nominal_, m.nominal_)
    np.testing.assert_allclose(again.reward_.theta, m.reward_.theta, rtol=1e-10, atol=0)


def test_a_version_1_file_without_the_python_section_loads_in_the_core():
    data = json.loads((DATA / "task_model_v1.json").read_text())
    del data["python"]
    m = lfd.TaskModel.from_json(json.dumps(data))
    assert m.classes_ == ("marker",) and m.n_components_ == 3


def test_a_version_1_file_from_before_the_prior_loads_with_a_report_of_a_fit_without_a_prior():
    """Version-1 files written before the IOC prior and the termination status hold reports without
    ``status``, the ``prior_*`` fields and the starts' ``status``/``restarts``: the core reads them as
    a fit without a prior, the status named by the termination text."""
    ref = np.load(DATA / "task_model_v1_reproduce.npz")
    data = json.loads((DATA / "task_model_v1.json").read_text())
    full = data["report"]
    old = {k: v for k, v in full.items() if k != "status" and not k.startswith("prior_")}
    old["starts"] = [{k: v for k, v in st.items() if k not in ("status", "restarts")}
                     for st in full["starts"]]  # fmt: skip
    m = lfd.TaskModel.from_json(json.dumps({**data, "report": old}))
    rep = m.report_
    assert rep["status"] == full["status"] == "max_iterations"
    assert [st["status"] for st in rep["starts"]] == [st["status"] for st in full["starts"]]
    assert all(st["restarts"] == 0 for st in rep["starts"])
    assert rep["prior_weight"] == rep["prior_lambda"] == rep["prior_loss"] == 0.0
    assert rep["prior_center"] == full["starts"][full["best_start"]]["init"]
    assert rep["prior_share"] == [0.0] * 4 and rep["prior_dominated"] == [False] * 4
    for k in ("theta", "loss", "sensitivity", "std_error", "well_determined", "termination", "components"):
        assert rep[k] == full[k], k
    # the eigenvectors as rows; the file holds nalgebra's (column-major data, rows, cols)
    flat, n, _ = full["gn_eigenvectors"]
    np.testing.assert_array_equal(rep["gn_eigenvectors"], np.reshape(flat, (n, n)).T)
    # the rest of the model is the same
    path = m.reproduce(goal=ref["goal"], obstacles=[lfd.Obstacle(ref["obstacle"], "marker")])
    _assert_plans_as_written(path, ref)
    again = lfd.TaskModel.from_json(m.to_json())
    assert again.report_ == rep


def test_a_version_1_report_reads_into_the_same_report_fields():
    data = json.loads((DATA / "task_model_v1.json").read_text())
    rep = lfd.TaskModel.load(DATA / "task_model_v1.json").report_
    full = data["report"]
    assert set(rep) == set(full) | {"loss_history", "n_iterations"}
    for k in set(full) - {"gn_eigenvectors", "iterations", "starts"}:
        assert rep[k] == full[k], k
    assert rep["iterations"] == full["iterations"] and rep["starts"] == full["starts"]
    assert rep["loss_history"] == [it["loss"] for it in full["iterations"]]
