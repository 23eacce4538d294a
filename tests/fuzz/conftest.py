"""Hypothesis profiles of the fuzz suite.

- ``ci`` (default): a bounded number of examples per entry point (see ``_fuzz.examples``),
  derandomised so that CI is deterministic; the whole ``tests/fuzz`` run stays within ~3 minutes.
- ``long`` (``LFD_FUZZ=long``): at least 2000 examples per entry point, random seeds.
"""

import os

from hypothesis import HealthCheck, settings

_COMMON = dict(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    print_blob=True,
)

settings.register_profile("ci", max_examples=40, derandomize=True, database=None, **_COMMON)
settings.register_profile("long", max_examples=2000, **_COMMON)
settings.load_profile("long" if os.environ.get("LFD_FUZZ") == "long" else "ci")
