"""Each task setting's default once (issue 25, Deliver 1): the core's ``TaskParams`` (the binding's
``lfd._core.TaskParams()``, built with no argument) is the reference; ``lfd.TaskModel``'s signature,
the binding's fit and ``lfd fit``'s flags must agree with it."""

import inspect

import numpy as np
import pytest

import lfd
from lfd import _core
from lfd.cli import build_parser

CORE = _core.TaskParams()

# TaskModel's argument -> `lfd fit`'s flag (dest)
CLI_FLAGS = {
    "n_components": "components", "exclude_radius": "exclude_radius", "soft_exclusion": "soft_exclusion",
    "refine_rounds": "refine_rounds", "n_samples": "samples", "n_starts": "starts", "max_iter": "max_iter",
    "seed": "seed", "n_threads": "threads", "classes": "classes",
}  # fmt: skip


def _core_default(name):
    """The core's default of TaskModel's argument `name`, as TaskModel takes it."""
    if name == "mpc":  # the core's MPC settings as lfd.MPC's arguments: those of lfd.MPC()
        return lfd.MPC(**CORE.mpc_args())
    return getattr(CORE, name)


def test_the_core_defaults_are_the_documented_ones():
    assert (CORE.n_components, CORE.exclude_radius, CORE.soft_exclusion, CORE.n_samples, CORE.seed) == (
        5, 0.0, False, None, 0
    )  # fmt: skip
    assert (CORE.dmp, CORE.classes, CORE.n_starts, CORE.max_iter, CORE.n_threads, CORE.refine_rounds) == (
        None, None, 1, 100, None, 2
    )  # fmt: skip


def test_taskmodel_signature_defaults_are_the_cores():
    sig = inspect.signature(lfd.TaskModel)
    assert set(sig.parameters) == set(lfd.TaskModel().get_params(deep=False))
    for name, p in sig.parameters.items():
        want = _core_default(name)
        if name == "mpc":  # None: lfd.MPC(), the core's settings
            assert p.default is None and lfd.MPC() == want, name
        else:
            assert p.default == want and type(p.default) is type(want), (name, p.default, want)


def test_cli_fit_flags_default_to_the_core():
    sub = next(a for a in build_parser()._actions if a.dest == "command" or a.choices)
    fit = sub.choices["fit"]
    defaults = {a.dest: a.default for a in fit._actions}
    for name, dest in CLI_FLAGS.items():
        assert defaults[dest] == _core_default(name), (name, defaults[dest], _core_default(name))
    # MPC flags left out: the task file's settings, else lfd.MPC()'s (the core's)
    assert all(defaults[d] is None for d in ("horizon", "lag", "walls", "d_bounds", "u_max"))


def test_the_fit_uses_the_core_defaults():
    # the binding's TaskParams with every argument left out is the core's default; a fit with
    # TaskModel's defaults records exactly those settings (refine_rounds 2 included: the binding
    # once fitted 0 rounds when the argument was left out)
    sc = lfd.paper.scenarios.corridor(seed=0)
    model = lfd.TaskModel(max_iter=2, mpc=sc.mpc).fit(list(sc.train)[:3])
    recorded = model._core.params()
    for name in ("n_components", "exclude_radius", "soft_exclusion", "n_samples", "seed", "dmp", "classes",
                 "n_starts", "n_threads", "refine_rounds"):  # fmt: skip
        assert getattr(recorded, name) == getattr(CORE, name), name
    assert recorded.max_iter == 2
    back = lfd.TaskModel.from_json(model.to_json())
    assert {k: v for k, v in back.get_params(deep=False).items() if k != "mpc"} == {
        k: v for k, v in model.get_params(deep=False).items() if k != "mpc"
    }
    assert back.mpc == sc.mpc


@pytest.mark.parametrize(
    "kw, needle",
    [({"n_components": 0}, "n_components"), ({"n_components": "many"}, "n_components"),
     ({"exclude_radius": -1.0}, "exclude_radius"), ({"n_samples": 2}, "n_samples"),
     ({"n_starts": 0}, "n_starts"), ({"max_iter": 0}, "max_iter"), ({"refine_rounds": 11}, "refine_rounds"),
     ({"n_threads": 0}, "n_threads"), ({"classes": ["a", "a"]}, "classes"), ({"seed": -1}, "seed")],
)  # fmt: skip
def test_values_are_checked_by_the_core_naming_the_argument(kw, needle):
    with pytest.raises(ValueError, match=needle):
        _core.TaskParams(**kw)
    sc = lfd.paper.scenarios.corridor(seed=0)
    with pytest.raises(ValueError, match=needle):
        lfd.TaskModel(**kw).fit(list(sc.train)[:3])


@pytest.mark.parametrize(
    "kw, needle",
    [({"n_components": 2.0}, "n_components"), ({"exclude_radius": "0"}, "exclude_radius"),
     ({"soft_exclusion": 1}, "soft_exclusion"), ({"n_starts": True}, "n_starts"),
     ({"classes": "ab"}, "classes"), ({"dmp": "hybrid"}, "dmp"), ({"mpc": {}}, "mpc"),
     ({"seed": np.float64(1)}, "seed")],
)  # fmt: skip
def test_types_are_checked_in_python_naming_the_argument(kw, needle):
    sc = lfd.paper.scenarios.corridor(seed=0)
    with pytest.raises(TypeError, match=needle):
        lfd.TaskModel(**kw).fit(list(sc.train)[:3])
