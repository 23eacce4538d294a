"""lfd: learning robot tasks from a few noisy human demonstrations.

An implementation of Ghalamzan, Paxton, Hager and Bascetta, "An Incremental Approach to Learning
Generalizable Robot Tasks from Human Demonstration" (ICRA 2015), with a Rust core:

- mimic: :class:`GaussianMixture` and :func:`nominal_path` (GMM/GMR),
- imitate: :class:`DMP`,
- emulate: :class:`Reward`, :class:`MPC`, :func:`plan` and :class:`IOC`,
- all three: :class:`TaskModel`.
"""

import sys as _sys  # noqa: I001

from . import dmp as _dmp
from . import gmm as _gmm  # noqa: I001

# Submodules used as namespaces: lfd.io, lfd.metrics, lfd.model_selection, lfd.paper (lfd.plot
# needs matplotlib and is imported on demand).
from . import io, metrics, model_selection, paper  # noqa: F401
from . import ioc as _ioc
from . import limits as _limits
from . import mpc as _mpc
from . import online as _online
from . import task as _task
from . import pose as _pose
from ._core import __version__
from .demo import Demo, Obstacle
from .dmp import *  # noqa: F403
from .errors import ConvergenceError, LfdError, LfdWarning, LinAlgError, NotFittedError
from .gmm import *  # noqa: F403
from .ioc import *  # noqa: F403
from .limits import *  # noqa: F403
from .mpc import *  # noqa: F403
from .online import *  # noqa: F403
from .task import *  # noqa: F403
from .pose import *  # noqa: F403

# lfd.scenarios, lfd.experiments, lfd.baselines: the former paths of the lfd.paper modules, kept
# as aliases of the same module objects (``import lfd.scenarios`` works).
from .paper import baselines, experiments, scenarios  # noqa: F401, E402

for _name in ("scenarios", "experiments", "baselines"):
    _sys.modules[f"{__name__}.{_name}"] = getattr(paper, _name)
del _name

__all__ = [
    "__version__", "Demo", "Obstacle", "LfdError", "LinAlgError", "ConvergenceError", "NotFittedError",
    "LfdWarning",
    *(n for m in (_gmm, _dmp, _mpc, _ioc, _limits, _online, _task, _pose) for n in m.__all__),
]  # fmt: skip
