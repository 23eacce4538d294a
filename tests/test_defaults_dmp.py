"""The DMP's defaults are the core's: every default of ``lfd.DMP.__init__`` (and of
``lfd.CartesianDMP``, which shares the settings) equals the one ``lfd._core.DmpParams()`` holds
with no arguments; ``None`` (``beta_z``, ``alpha_s``) means the core's rule (``alpha_z / 4``,
``-ln 0.01``), and a default DMP's full core settings are the core's defaults, field for field.
"""

from __future__ import annotations

import inspect
import json
import math

import pytest

import lfd
from lfd import _core
from lfd.dmp import _PARAM_NAMES

CORE = _core.DmpParams()
RESOLVED = {"beta_z": CORE.alpha_z / 4.0, "alpha_s": -math.log(0.01)}


def _defaults(cls):
    sig = inspect.signature(cls.__init__)
    return {k: p.default for k, p in sig.parameters.items() if k != "self"}


@pytest.mark.parametrize("cls", [lfd.DMP, lfd.CartesianDMP])
def test_every_setting_default_is_the_cores(cls):
    d = _defaults(cls)
    assert set(_PARAM_NAMES) <= set(d)
    for k in _PARAM_NAMES:
        if d[k] is None:  # the core's rule, resolved by the core
            assert k in RESOLVED, k
            assert getattr(CORE, k) == RESOLVED[k], k
        else:
            assert d[k] == getattr(CORE, k), k
    assert d["n_threads"] is None  # all cores (rayon), not a DMP setting of the core


def test_a_default_dmp_resolves_to_the_core_defaults_field_for_field():
    assert json.loads(lfd.DMP()._core_params().to_json()) == json.loads(CORE.to_json())
    assert lfd.DMP()._settings() == json.loads(CORE.to_json())
    full = json.loads(CORE.to_json())
    # the fixed fields (not settings): overlap 0.5, widths from it, RK4 with one sub-step at least,
    # the goal correction, the demonstration's own end, the start compensation
    assert {k: full[k] for k in ("overlap", "widths", "integrator", "substeps")} == {
        "overlap": 0.5, "widths": None, "integrator": "rk4", "substeps": 1,
    }  # fmt: skip
    assert (full["reach_goal"], full["rest_at_end"], full["start_compensation"]) == (True, False, True)


def test_the_dmp_has_at_most_ten_settings():
    assert len(_defaults(lfd.DMP)) <= 10
    assert set(_defaults(lfd.DMP)) == {*_PARAM_NAMES, "n_threads"}


def test_movement_primitives_compatible_sets_the_fixed_fields_in_the_core():
    for smooth in (False, True):
        m = lfd.DMP.movement_primitives_compatible(12, smooth_scaling=smooth)
        full = m._settings()
        assert full == json.loads(_core.DmpParams.movement_primitives_compatible(12, smooth).to_json())
        assert (full["formulation"], full["overlap"], full["integrator"], full["ridge"]) == (
            "2013" if smooth else "plain", 0.8, "rk4-mp", 0.0,
        )  # fmt: skip
        assert (full["reach_goal"], full["rest_at_end"], full.get("start_compensation", False)) == (
            False, True, False,
        )  # fmt: skip
