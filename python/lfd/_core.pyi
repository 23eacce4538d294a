"""Type stubs of the compiled extension module ``lfd._core`` (hand-written).

Every entry point: ints out of range (negative, >= 2**64) raise ValueError naming the argument;
``n_threads`` is None (all cores) or 1 ..= 256; an allocation the request cannot get raises
MemoryError naming the argument that sized it; the long calls (``fit_gmm``, ``Mixture.sample``,
``DmpModel.rollout`` / ``rollout_batch``, ``nominal_path``, ``plan``, ``plan_batch``,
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
    n_starts: int,
    max_iter: int,
    n_threads: int | None = None,
    callback: Any = None,
    soft_exclusion: bool = False,
) -> Any: ...

class Scores:
    """Section V's scores per demo (``TaskModelCore.score``)."""

    @property
    def mse_r(self) -> NDArray[np.float64]: ...
    @property
    def mse_av(self) -> NDArray[np.float64]: ...
    @property
    def pr(self) -> NDArray[np.float64]: ...

def scores_mse(paths: list[NDArray[np.float64]], demos: list[NDArray[np.float64]]) -> NDArray[np.float64]: ...
def scores_precision(mse_r: NDArray[np.float64], mse_av: NDArray[np.float64]) -> NDArray[np.float64]: ...

class Trajectory:
    """A timed path (``timed``)."""

    @property
    def t(self) -> NDArray[np.float64]: ...
    @property
    def x(self) -> NDArray[np.float64]: ...
    @property
    def xd(self) -> NDArray[np.float64]: ...
    @property
    def xdd(self) -> NDArray[np.float64]: ...

def timed(x: NDArray[np.float64], duration: float) -> Trajectory: ...
