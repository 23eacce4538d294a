"""Type stubs of the compiled extension module ``lfd._core`` (hand-written).

Every entry point: ints out of range (negative, >= 2**64) raise ValueError naming the argument;
``n_threads`` is None (all cores) or 1 ..= 256; an allocation the request cannot get raises
MemoryError naming the argument that sized it; the long calls (``fit_gmm``, ``Mixture.sample``,
``DmpModel.rollout`` / ``rollout_batch``, ``nominal_path``, ``plan``, ``plan_batch``,
``TaskModelCore.reproduce`` / ``reproduce_batch``) release the GIL and answer Ctrl-C
(KeyboardInterrupt) between chunks of work; an internal panic is raised as ``LfdError``.
"""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__version__: str

class LfdError(Exception): ...
class LinAlgError(LfdError): ...
class ConvergenceError(LfdError): ...

# ---- gmm / gmr -------------------------------------------------------------

class Mixture:
    """A fitted Gaussian mixture (immutable); the arrays are copies."""

    def __init__(
        self,
        weights: NDArray[np.float64],
        means: NDArray[np.float64],
        covariances: NDArray[np.float64],
        covariance_type: str = "full",
    ) -> None: ...
    @property
    def covariance_type(self) -> str: ...
    @property
    def n_components(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def weights(self) -> NDArray[np.float64]: ...
    @property
    def means(self) -> NDArray[np.float64]: ...
    @property
    def covariances(self) -> NDArray[np.float64]: ...  # (K, d, d), also for "diag"
    @property
    def precisions(self) -> NDArray[np.float64]: ...
    @property
    def precisions_cholesky(self) -> NDArray[np.float64]: ...
    def n_parameters(self) -> int: ...
    def score_samples(self, x: NDArray[np.float64], n_threads: int | None = None) -> NDArray[np.float64]: ...
    def predict_proba(self, x: NDArray[np.float64], n_threads: int | None = None) -> NDArray[np.float64]: ...
    def weighted_log_prob(
        self, x: NDArray[np.float64], n_threads: int | None = None
    ) -> NDArray[np.float64]: ...
    def regress(
        self, x_in: NDArray[np.float64], in_dims: list[int], n_threads: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def sample(self, n_samples: int, seed: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> Mixture: ...

def simd_kernels() -> str: ...
def fit_gmm(
    x: NDArray[np.float64],
    sample_weight: NDArray[np.float64] | None,
    n_components: int,
    covariance_type: str,
    tol: float,
    reg_covar: float,
    max_iter: int,
    n_init: int,
    init_params: str,
    weights_init: NDArray[np.float64] | None,
    means_init: NDArray[np.float64] | None,
    covariances_init: NDArray[np.float64] | None,
    precisions_init: NDArray[np.float64] | None,
    seed: int,
    n_threads: int | None,
) -> tuple[Mixture, bool, int, float, list[float]]: ...
def kmeans(
    x: NDArray[np.float64],
    n_clusters: int,
    sample_weight: NDArray[np.float64] | None = None,
    seed: int = 0,
    max_iter: int = 300,
    tol: float = 1e-4,
) -> tuple[NDArray[np.float64], NDArray[np.int64], float, int]: ...
def nominal_path(
    demos: list[NDArray[np.float64]],
    obstacles: list[list[NDArray[np.float64]]],
    n_components: int,
    exclude_radius: float,
    seed: int,
    n_samples: int | None,
    n_threads: int | None,
) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], Mixture, bool, int, list[float], int
]: ...


# ---- dmp -------------------------------------------------------------------

def dmp_check_params(
    *, n_basis: int, formulation: str, alpha_z: float, beta_z: float, alpha_s: float, overlap: float,
    widths: list[float] | None, integrator: str, substeps: int, regression: str, ridge: float,
    reach_goal: bool = True, rest_at_end: bool = False,
) -> None: ...
def dmp_fit(
    path: np.ndarray, dt: float,
    velocities: np.ndarray | None = None, accelerations: np.ndarray | None = None,
    *, n_basis: int, formulation: str, alpha_z: float, beta_z: float, alpha_s: float, overlap: float,
    widths: list[float] | None, integrator: str, substeps: int, regression: str, ridge: float,
    reach_goal: bool = True, rest_at_end: bool = False,
) -> DmpModel: ...

class DmpModel:
    """A fitted DMP (lfd.DMP holds one)."""

    weights: np.ndarray  # (d, n_basis)
    centers: np.ndarray
    widths: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    start_velocity: np.ndarray
    degenerate: list[bool]
    dt: float
    n_samples: int
    dim: int
    duration: float
    def rollout(
        self, start: np.ndarray | None = None, goal: np.ndarray | None = None, duration: float | None = None,
        n_steps: int | None = None, t_end: float | None = None, start_velocity: np.ndarray | None = None,
        learnt_start_velocity: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...  # y, yd, ydd (n, d); t (n,)
    def rollout_batch(
        self, starts: np.ndarray, goals: np.ndarray,
        duration: float | None = None, n_steps: int | None = None, t_end: float | None = None,
        start_velocity: np.ndarray | None = None, n_threads: int | None = None,
        learnt_start_velocity: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...  # Y, YD, YDD (b, n, d); t (n,)
    def transformed_start_velocity(
        self, start: np.ndarray | None = None, goal: np.ndarray | None = None
    ) -> np.ndarray: ...
    def forcing(self, s: np.ndarray) -> np.ndarray: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> DmpModel: ...


# ---- reward / mpc ----------------------------------------------------------
# Reward as (Q (p,), classes, R_inv (K, p)); obstacles as (positions (n, p), classes);
# MPC settings as the dict of lfd.MPC._core(); plans as dicts of arrays.

def reward_check(q: np.ndarray, classes: list[str], r_inv: np.ndarray) -> None: ...
def reward_eval(
    q: np.ndarray,
    classes: list[str],
    r_inv: np.ndarray,
    x: np.ndarray,
    nominal_point: np.ndarray,
    obs_pos: np.ndarray,
    obs_cls: list[str],
    what: str,
) -> Any: ...
def mpc_check(params: dict) -> None: ...
def path_normals(nominal: np.ndarray) -> np.ndarray: ...
def plan(
    nominal: np.ndarray,
    obs_pos: np.ndarray,
    obs_cls: list[str],
    q: np.ndarray,
    classes: list[str],
    r_inv: np.ndarray,
    params: dict,
) -> dict[str, np.ndarray]: ...
def plan_batch(
    nominals: list[np.ndarray],
    environments: list[tuple[np.ndarray, list[str]]],
    q: np.ndarray,
    classes: list[str],
    r_inv: np.ndarray,
    params: dict,
    n_threads: int | None = None,
) -> list[dict[str, np.ndarray]]: ...


# ---- ioc -------------------------------------------------------------------
# Demos as (points (T, p), obstacle positions (n, p), obstacle classes); nominals as a list of
# one (T, p) array or one per demo; the MPC settings as the dict of lfd.MPC._core().

class IocParams:
    """The core's IocParams, checked once by its setters; None keeps the core's default."""
    def __init__(
        self,
        classes: Sequence[str],
        mpc: dict,
        *,
        n_starts: int | None = None,
        seed: int | None = None,
        max_iter: int | None = None,
        gradient: str | None = None,
        init: Sequence[float] | np.ndarray | None = None,
        n_threads: int | None = None,
        first_step: float | None = None,
        start_spread: float | None = None,
        fd_step: float | None = None,
        gtol: float | None = None,
        identifiability_threshold: float | None = None,
        prior_weight: float | None = None,
    ) -> None: ...
    def with_gradient(self, gradient: str) -> IocParams: ...
    def with_init(self, init: Sequence[float] | np.ndarray) -> IocParams: ...
    @property
    def classes(self) -> list[str]: ...
    @property
    def n_starts(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def gradient(self) -> str: ...
    @property
    def init(self) -> NDArray[np.float64] | None: ...
    @property
    def n_threads(self) -> int | None: ...
    @property
    def first_step(self) -> float: ...
    @property
    def start_spread(self) -> float: ...
    @property
    def fd_step(self) -> float: ...
    @property
    def gtol(self) -> float: ...
    @property
    def identifiability_threshold(self) -> float: ...
    @property
    def prior_weight(self) -> float: ...

class IocIteration:
    @property
    def start(self) -> int: ...
    @property
    def iteration(self) -> int: ...
    @property
    def loss(self) -> float: ...
    @property
    def grad_norm(self) -> float: ...
    @property
    def n_forward(self) -> int: ...
    @property
    def elapsed(self) -> float: ...
    @property
    def theta(self) -> NDArray[np.float64]: ...

class IocStart:
    @property
    def init(self) -> NDArray[np.float64]: ...
    @property
    def theta(self) -> NDArray[np.float64]: ...
    @property
    def loss(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def n_forward(self) -> int: ...
    @property
    def termination(self) -> str: ...
    @property
    def status(self) -> str: ...
    @property
    def restarts(self) -> int: ...
    @property
    def wall_time(self) -> float: ...

class IocReport:
    @property
    def components(self) -> list[str]: ...
    @property
    def iterations(self) -> list[IocIteration]: ...
    @property
    def loss_history(self) -> NDArray[np.float64]: ...
    @property
    def starts(self) -> list[IocStart]: ...
    @property
    def best_start(self) -> int: ...
    @property
    def theta(self) -> NDArray[np.float64]: ...
    @property
    def loss(self) -> float: ...
    @property
    def grad_norm(self) -> float: ...
    @property
    def n_forward(self) -> int: ...
    @property
    def termination(self) -> str: ...
    @property
    def status(self) -> str: ...
    @property
    def failed(self) -> bool: ...
    @property
    def prior_weight(self) -> float: ...
    @property
    def prior_lambda(self) -> float: ...
    @property
    def prior_center(self) -> NDArray[np.float64]: ...
    @property
    def prior_loss(self) -> float: ...
    @property
    def prior_share(self) -> NDArray[np.float64]: ...
    @property
    def prior_dominated(self) -> NDArray[np.bool_]: ...
    @property
    def wall_time(self) -> float: ...
    @property
    def rms_residual(self) -> float: ...
    @property
    def gn_eigenvalues(self) -> NDArray[np.float64]: ...
    @property
    def gn_eigenvectors(self) -> NDArray[np.float64]: ...
    @property
    def sensitivity(self) -> NDArray[np.float64]: ...
    @property
    def relative_sensitivity(self) -> NDArray[np.float64]: ...
    @property
    def std_error(self) -> NDArray[np.float64]: ...
    @property
    def well_determined(self) -> NDArray[np.bool_]: ...

class IocEvaluation:
    @property
    def loss(self) -> float: ...
    @property
    def gradient(self) -> NDArray[np.float64]: ...
    @property
    def jtj(self) -> NDArray[np.float64]: ...
    @property
    def n_residuals(self) -> int: ...

def ioc_fit(
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    params: IocParams,
    callback: Callable[[IocIteration], object] | None = None,
) -> IocReport: ...
def ioc_evaluate(
    theta: np.ndarray,
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    params: IocParams,
) -> IocEvaluation: ...
def ioc_initial_theta(
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    classes: list[str],
) -> np.ndarray: ...
def reward_to_theta(
    q: np.ndarray, reward_classes: list[str], r_inv: np.ndarray, classes: list[str], name: str
) -> NDArray[np.float64]: ...


# ---- task / io -------------------------------------------------------------

def task_fit(
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    *,
    n_components: int,
    exclude_radius: float,
    n_samples: int | None,
    seed: int,
    dmp: dict[str, Any],
    mpc: dict[str, Any],
    classes: list[str] | None,
    ioc: dict[str, Any],
    callback: Callable[[int, float], object] | None = None,  # True stops; an exception aborts
    soft_exclusion: bool = False,
) -> Any: ...
