"""Type stubs of the compiled extension module ``lfd._core`` (hand-written).

Every entry point: ints out of range (negative, >= 2**64) raise ValueError naming the argument;
``n_threads`` is None (all cores) or 1 ..= 256; an allocation the request cannot get raises
MemoryError naming the argument that sized it; the long calls (``GmmParams.fit``, ``Mixture.sample``,
``DmpModel.rollout`` / ``rollout_batch``, ``nominal_path``, ``select_n_components``, ``plan``, ``plan_batch``,
``TaskModelCore.reproduce`` / ``reproduce_batch``) release the GIL and answer Ctrl-C
(KeyboardInterrupt) between chunks of work; an internal panic is raised as ``LfdError``.
"""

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
    ) -> Conditional: ...
    def predict(self, x: NDArray[np.float64], n_threads: int | None = None) -> NDArray[np.int64]: ...
    def score(
        self,
        x: NDArray[np.float64],
        sample_weight: NDArray[np.float64] | None = None,
        n_threads: int | None = None,
    ) -> float: ...
    def bic(self, x: NDArray[np.float64], n_threads: int | None = None) -> float: ...
    def aic(self, x: NDArray[np.float64], n_threads: int | None = None) -> float: ...
    def sample(self, n_samples: int, seed: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> Mixture: ...

class Conditional:
    """GMR's conditional mean (n, d_out) and covariance (n, d_out, d_out) of a query batch."""

    @property
    def mean(self) -> NDArray[np.float64]: ...
    @property
    def cov(self) -> NDArray[np.float64]: ...

class GmmParams:
    """Validated settings of a mixture fit, built and checked once by the core."""

    def __init__(
        self,
        n_components: int,
        *,
        covariance_type: str = "full",
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        max_iter: int = 100,
        n_init: int = 1,
        init_params: str = "kmeans",
        weights_init: NDArray[np.float64] | None = None,
        means_init: NDArray[np.float64] | None = None,
        covariances_init: NDArray[np.float64] | None = None,
        precisions_init: NDArray[np.float64] | None = None,
        seed: int = 0,
        n_threads: int | None = None,
    ) -> None: ...
    @property
    def n_components(self) -> int: ...
    @property
    def covariance_type(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def n_threads(self) -> int | None: ...
    def fit(self, x: NDArray[np.float64], sample_weight: NDArray[np.float64] | None = None) -> GmmFit: ...

class GmmFit:
    """A fit's mixture and its EM diagnostics."""

    @property
    def mixture(self) -> Mixture: ...
    @property
    def converged(self) -> bool: ...
    @property
    def n_iter(self) -> int: ...
    @property
    def lower_bound(self) -> float: ...
    @property
    def lower_bounds(self) -> NDArray[np.float64]: ...

class KMeans:
    @property
    def centers(self) -> NDArray[np.float64]: ...
    @property
    def labels(self) -> NDArray[np.int64]: ...
    @property
    def inertia(self) -> float: ...
    @property
    def n_iter(self) -> int: ...
    @property
    def converged(self) -> bool: ...

class NominalParams:
    """Validated settings of the nominal path, built and checked once by the core."""

    def __init__(
        self,
        n_components: int,
        *,
        exclude_radius: float = 0.0,
        soft_exclusion: bool = False,
        n_samples: int | None = None,
        seed: int = 0,
        n_threads: int | None = None,
    ) -> None: ...
    @property
    def n_components(self) -> int: ...
    @property
    def exclude_radius(self) -> float: ...
    @property
    def soft_exclusion(self) -> bool: ...
    @property
    def n_samples(self) -> int | None: ...
    @property
    def seed(self) -> int: ...
    @property
    def n_threads(self) -> int | None: ...

class NominalPath:
    @property
    def times(self) -> NDArray[np.float64]: ...
    @property
    def mean(self) -> NDArray[np.float64]: ...
    @property
    def cov(self) -> NDArray[np.float64]: ...
    @property
    def mixture(self) -> Mixture: ...
    @property
    def converged(self) -> bool: ...
    @property
    def n_iter(self) -> int: ...
    @property
    def lower_bounds(self) -> NDArray[np.float64]: ...
    @property
    def n_excluded(self) -> int: ...
    @property
    def n_points(self) -> int: ...

class Selection:
    """The number of components chosen by BIC: the winner, the candidates tried, their BIC."""

    @property
    def n_components(self) -> int: ...
    @property
    def candidates(self) -> NDArray[np.int64]: ...
    @property
    def bic(self) -> NDArray[np.float64]: ...

def simd_kernels() -> str: ...
def kmeans(
    x: NDArray[np.float64],
    n_clusters: int,
    sample_weight: NDArray[np.float64] | None = None,
    seed: int = 0,
    max_iter: int = 300,
    tol: float = 1e-4,
) -> KMeans: ...
def nominal_path(
    demos: list[NDArray[np.float64]],
    obstacles: list[list[NDArray[np.float64]]],
    params: NominalParams,
) -> NominalPath: ...
def select_n_components(
    demos: list[NDArray[np.float64]],
    obstacles: list[list[NDArray[np.float64]]],
    params: NominalParams,
    candidates: list[int],
) -> Selection: ...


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
# Obstacles as (positions (n, p), classes). Reward, Mpc and Plan wrap the core types; each is
# built and checked once by the core.

class Reward:
    def __init__(self, q: np.ndarray, classes: list[str], r_inv: np.ndarray) -> None: ...
    @staticmethod
    def from_theta(theta: np.ndarray, classes: list[str]) -> Reward: ...
    @property
    def theta(self) -> np.ndarray: ...
    @property
    def q(self) -> np.ndarray: ...
    @property
    def classes(self) -> list[str]: ...
    @property
    def r_inv(self) -> np.ndarray: ...
    @property
    def dim(self) -> int: ...
    def value(
        self, x: np.ndarray, nominal_point: np.ndarray, obs_pos: np.ndarray, obs_cls: list[str]
    ) -> float: ...
    def gradient(
        self, x: np.ndarray, nominal_point: np.ndarray, obs_pos: np.ndarray, obs_cls: list[str]
    ) -> np.ndarray: ...
    def hessian(
        self, x: np.ndarray, nominal_point: np.ndarray, obs_pos: np.ndarray, obs_cls: list[str]
    ) -> np.ndarray: ...
    def theta_gradient(
        self, x: np.ndarray, nominal_point: np.ndarray, obs_pos: np.ndarray, obs_cls: list[str]
    ) -> np.ndarray: ...
    def mixed(
        self, x: np.ndarray, nominal_point: np.ndarray, obs_pos: np.ndarray, obs_cls: list[str]
    ) -> np.ndarray: ...

class Mpc:
    def __init__(
        self,
        *,
        horizon: int,
        lag: float,
        u_max: float | None,
        d_min: list[float] | None,
        d_max: list[float] | None,
        a: np.ndarray | None,
        b: np.ndarray | None,
        max_iter: int,
        tol: float,
        solver: str,
    ) -> None: ...
    @property
    def horizon(self) -> int: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def tol(self) -> float: ...
    @property
    def solver(self) -> str: ...

class Plan:
    @property
    def path(self) -> np.ndarray: ...
    @property
    def offsets(self) -> np.ndarray: ...
    @property
    def commands(self) -> np.ndarray: ...
    @property
    def iterations(self) -> np.ndarray: ...
    @property
    def converged(self) -> np.ndarray: ...

def path_normals(nominal: np.ndarray) -> np.ndarray: ...
def plan(
    nominal: np.ndarray,
    obs_pos: np.ndarray,
    obs_cls: list[str],
    reward: Reward,
    mpc: Mpc,
) -> Plan: ...
def plan_batch(
    nominals: list[np.ndarray],
    environments: list[tuple[np.ndarray, list[str]]],
    reward: Reward,
    mpc: Mpc,
    n_threads: int | None = None,
) -> list[Plan]: ...


# ---- ioc -------------------------------------------------------------------
# Demos as (points (T, p), obstacle positions (n, p), obstacle classes); nominals as a list of
# one (T, p) array or one per demo; settings as the dict of lfd.IOC._settings().

def ioc_fit(
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    classes: list[str],
    mpc: dict,
    settings: dict,
    callback: Any = None,
) -> tuple[np.ndarray, dict]: ...
def ioc_evaluate(
    theta: np.ndarray,
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    classes: list[str],
    mpc: dict,
    settings: dict,
) -> tuple[float, np.ndarray, np.ndarray]: ...
def ioc_initial_theta(
    demos: list[tuple[np.ndarray, np.ndarray, list[str]]],
    nominals: list[np.ndarray],
    classes: list[str],
) -> np.ndarray: ...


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
    callback: Any = None,
    soft_exclusion: bool = False,
) -> TaskModelCore: ...

class TaskModelCore:
    """A fitted task model (the core behind lfd.TaskModel); built by ``task_fit`` or ``from_json``."""

    def nominal(self) -> np.ndarray: ...  # (T, p)
    def nominal_cov(self) -> np.ndarray: ...  # (T, p, p)
    def start(self) -> np.ndarray: ...
    def goal(self) -> np.ndarray: ...
    def dim(self) -> int: ...
    def n_samples(self) -> int: ...
    def reward(self) -> tuple[np.ndarray, list[str], np.ndarray]: ...  # Q (p,), classes, R_inv (K, p)
    def mixture_json(self) -> str: ...
    def dmp_json(self) -> str: ...
    def report_json(self) -> str: ...
    def nominal_for(self, start: np.ndarray | None = None, goal: np.ndarray | None = None) -> np.ndarray: ...
    def reproduce(
        self, start: np.ndarray | None, goal: np.ndarray | None, positions: np.ndarray, classes: list[str]
    ) -> dict[str, np.ndarray]: ...
    def reproduce_batch(
        self,
        starts: np.ndarray,
        goals: np.ndarray,
        environments: list[tuple[np.ndarray, list[str]]],
        n_threads: int | None = None,
    ) -> list[dict[str, np.ndarray]]: ...
    def score(
        self, demos: list[tuple[np.ndarray, np.ndarray, list[str]]], goals: np.ndarray | None = None
    ) -> tuple[list[float], list[float], list[float]]: ...  # mse_r, mse_av, pr per demo
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str, expect_classes: list[str] | None = None) -> TaskModelCore: ...
