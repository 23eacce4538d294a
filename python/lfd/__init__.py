"""lfd: learning robot tasks from a few noisy human demonstrations.

An implementation of Ghalamzan, Paxton, Hager and Bascetta, "An Incremental Approach to Learning
Generalizable Robot Tasks from Human Demonstration" (ICRA 2015), with a Rust core:

- mimic: :class:`GaussianMixture` and :func:`nominal_path` (GMM/GMR),
- imitate: :class:`DMP`,
- emulate: :class:`Reward`, :class:`MPC`, :func:`plan` and :class:`IOC`,
- all three: :class:`TaskModel`.
"""

from . import dmp as _dmp
from . import gmm as _gmm  # noqa: I001

# Submodules used as namespaces: lfd.io, lfd.metrics, lfd.scenarios (lfd.plot, lfd.experiments
# and lfd.baselines need matplotlib or the peers and are imported on demand), lfd.model_selection.
from . import io, metrics, model_selection, scenarios  # noqa: F401
from . import ioc as _ioc
from . import mpc as _mpc
from . import task as _task
from ._core import __version__
from .demo import Demo, Obstacle
from .dmp import *  # noqa: F403
from .errors import ConvergenceError, LfdError, LinAlgError, NotFittedError
from .gmm import *  # noqa: F403
from .ioc import *  # noqa: F403
from .mpc import *  # noqa: F403
from .task import *  # noqa: F403

__all__ = [
    "__version__",
    "Demo",
    "Obstacle",
    "LfdError",
    "LinAlgError",
    "ConvergenceError",
    "NotFittedError",
    *_gmm.__all__,
    *_dmp.__all__,
    *_mpc.__all__,
    *_ioc.__all__,
    *_task.__all__,
]
