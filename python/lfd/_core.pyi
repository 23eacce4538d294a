"""Type stubs of the compiled extension module ``lfd._core`` (hand-written).

Every entry point: ints out of range (negative, >= 2**64) raise ValueError naming the argument;
``n_threads`` is None (all cores) or 1 ..= 256; an allocation the request cannot get raises
MemoryError naming the argument that sized it; the long calls (``GmmParams.fit``, ``Mixture.sample``,
``DmpModel.rollout`` / ``rollout_batch``, ``nominal_path``, ``select_n_components``, ``plan``, ``plan_batch``,
``TaskModelCore.reproduce`` / ``reproduce_batch``) release the GIL and answer Ctrl-C
(KeyboardInterrupt) between chunks of work; an internal panic is raised as ``LfdError``.
"""

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

__version__: str

class LfdError(Exception): ...
class LinAlgError(LfdError): ...
class ConvergenceError(LfdError): ...

def _panic_for_test(kind: str) -> None:
    """Test only: panics inside the binding helper ``kind`` ("guard", "run", "interruptible")."""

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
    """Validated settings of a mixture fit, built and checked once by the core (``None``: the
    core's default, read back by the properties)."""

    def __init__(
        self,
        n_components: int | None = None,
        *,
        covariance_type: str | None = None,
        tol: float | None = None,
        reg_covar: float | None = None,
        max_iter: int | None = None,
        n_init: int | None = None,
        init_params: str | None = None,
        weights_init: NDArray[np.float64] | None = None,
        means_init: NDArray[np.float64] | None = None,
        covariances_init: NDArray[np.float64] | None = None,
        precisions_init: NDArray[np.float64] | None = None,
        seed: int | None = None,
        n_threads: int | None = None,
    ) -> None: ...
    @property
    def n_components(self) -> int: ...
    @property
    def covariance_type(self) -> str: ...
    @property
    def tol(self) -> float: ...
    @property
    def reg_covar(self) -> float: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def n_init(self) -> int: ...
    @property
    def init_params(self) -> str: ...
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
        n_components: int | None = None,
        *,
        exclude_radius: float | None = None,
        soft_exclusion: bool | None = None,
        n_samples: int | None = None,
        seed: int | None = None,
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
def resample(points: NDArray[np.float64], t: int) -> NDArray[np.float64]: ...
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

class DmpParams:
    """DMP settings, built and checked once by the core (lfd.DMP holds one)."""

    def __init__(
        self, *, n_basis: int | None = None, formulation: str | None = None, alpha_z: float | None = None,
        beta_z: float | None = None, alpha_s: float | None = None, regression: str | None = None,
        ridge: float | None = None, base: DmpParams | None = None,
    ) -> None: ...
    @staticmethod
    def movement_primitives_compatible(n_basis: int, smooth_scaling: bool) -> DmpParams: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> DmpParams: ...
    @property
    def n_basis(self) -> int: ...
    @property
    def formulation(self) -> str: ...
    @property
    def alpha_z(self) -> float: ...
    @property
    def beta_z(self) -> float: ...
    @property
    def alpha_s(self) -> float: ...
    @property
    def regression(self) -> str: ...
    @property
    def ridge(self) -> float: ...

def dmp_fit(
    path: np.ndarray, dt: float, params: DmpParams,
    velocities: np.ndarray | None = None, accelerations: np.ndarray | None = None,
) -> DmpModel: ...

class DmpModel:
    """A fitted DMP (lfd.DMP holds one)."""

    weights: np.ndarray  # (d, n_basis)
    centers: np.ndarray
    widths: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    start_velocity: np.ndarray
    compensation: np.ndarray
    degenerate: list[bool]
    dt: float
    n_samples: int
    dim: int
    duration: float
    params: DmpParams  # the settings it was fitted with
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
    def phase(self, t: np.ndarray, duration: float | None = None) -> np.ndarray: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> DmpModel: ...

# ---- quaternion DMP (full pose, lfd.CartesianDMP) --------------------------

def qdmp_fit(orientations: np.ndarray, dt: float, params: DmpParams) -> QDmpModel: ...

class QDmpModel:
    """A fitted quaternion DMP (the orientation part of lfd.CartesianDMP)."""

    weights: np.ndarray  # (3, n_basis)
    start: np.ndarray  # (4,)
    goal: np.ndarray  # (4,)
    dt: float
    n_samples: int
    duration: float
    def rollout(
        self, start: np.ndarray | None = None, goal: np.ndarray | None = None, duration: float | None = None,
        n_steps: int | None = None, substeps: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...  # q (n, 4), omega (n, 3), t (n,)
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> QDmpModel: ...

def unit_quaternions(orientations: np.ndarray, name: str = "orientations") -> np.ndarray: ...

class PoseGmm:
    """A Riemannian mixture over (t, x, q) (lfd.nominal_pose)."""

    weights: np.ndarray  # (K,)
    mean_orientations: np.ndarray  # (K, 4)
    log_likelihood: float
    n_iter: int
    @staticmethod
    def fit(
        t: np.ndarray, x: np.ndarray, orientations: np.ndarray, n_components: int,
        max_iter: int = 100, tol: float = 1e-6, reg_covar: float = 1e-6,
    ) -> PoseGmm: ...
    def regress(
        self, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...  # x, q, x_cov, r_cov


# ---- reward / mpc ----------------------------------------------------------
# Obstacles as (positions (n, p), classes). Reward, Mpc and Plan wrap the core types; each is
# built and checked once by the core.

class Reward:
    def __init__(self, q: np.ndarray, classes: list[str], r_inv: list[np.ndarray]) -> None: ...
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
    """Validated MPC settings (``None``: the core's default, read back by the properties)."""

    def __init__(
        self,
        *,
        horizon: int | None = None,
        lag: float | None = None,
        u_max: float | None = None,
        d_min: list[float] | None = None,
        d_max: list[float] | None = None,
        a: np.ndarray | None = None,
        b: np.ndarray | None = None,
        max_iter: int | None = None,
        tol: float | None = None,
        solver: str | None = None,
    ) -> None: ...
    @property
    def horizon(self) -> int: ...
    @property
    def lag(self) -> float | None: ...
    @property
    def u_max(self) -> float | None: ...
    @property
    def d_bounds(self) -> tuple[list[float], list[float]] | None: ...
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
    @property
    def warnings(self) -> list[str]: ...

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

# ---- online ----------------------------------------------------------------

class OnlinePlanner:
    def __init__(
        self,
        nominal: np.ndarray,
        reward: Reward,
        mpc: Mpc,
        max_obstacles: int,
        dt: float,
        phase_gain: float | None = None,
        limits: Limits | None = None,
    ) -> None: ...
    def step(
        self,
        obstacles: np.ndarray,
        velocities: np.ndarray | None = None,
        actual: np.ndarray | None = None,
        classes: list[str] | None = None,
        trajectory: np.ndarray | None = None,
    ) -> np.ndarray: ...
    def set_nominal(self, nominal: np.ndarray) -> None: ...
    def retarget(
        self,
        model: TaskModelCore,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        via_times: np.ndarray | None = None,
        via_points: np.ndarray | None = None,
    ) -> None: ...
    @property
    def nominal(self) -> np.ndarray: ...
    @property
    def phase_gain(self) -> float: ...
    def reset(self) -> None: ...
    @property
    def done(self) -> bool: ...
    @property
    def sample(self) -> int: ...
    @property
    def phase(self) -> float: ...
    @property
    def position(self) -> np.ndarray: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def ticks(self) -> int: ...
    @property
    def step_limits(self) -> tuple[float, float] | None: ...


# ---- limits ----------------------------------------------------------------

class Limits:
    """Speed and acceleration limits (length / s, length / s^2), finite and > 0."""
    def __init__(self, max_speed: float, max_accel: float) -> None: ...
    @property
    def max_speed(self) -> float: ...
    @property
    def max_accel(self) -> float: ...
    def at_duration(self, duration: float) -> Limits: ...

def path_peaks(x: NDArray[np.float64], duration: float) -> tuple[float, float]: ...
def demo_peaks(demos: list[NDArray[np.float64]]) -> tuple[float, float]: ...
def limited_duration(x: NDArray[np.float64], duration: float, limits: Limits) -> float: ...


# ---- ioc -------------------------------------------------------------------
# Demos as (points (T, p), obstacle positions (n, p), obstacle classes); nominals as a list of
# one (T, p) array or one per demo; the MPC settings as an Mpc.

class IocParams:
    """The core's IocParams, checked once by its setters; None keeps the core's default."""
    def __init__(
        self,
        classes: Sequence[str],
        mpc: Mpc,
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
    demos: list[Demo],
    nominals: list[np.ndarray],
    params: IocParams,
    callback: Callable[[IocIteration], object] | None = None,
) -> IocReport: ...
def ioc_evaluate(
    theta: np.ndarray,
    demos: list[Demo],
    nominals: list[np.ndarray],
    params: IocParams,
) -> IocEvaluation: ...
def ioc_initial_theta(
    demos: list[Demo],
    nominals: list[np.ndarray],
    classes: list[str],
) -> np.ndarray: ...
def reward_to_theta(reward: Reward, classes: list[str], name: str) -> NDArray[np.float64]: ...


# ---- task / io -------------------------------------------------------------

class Demo:
    """One demonstration (the core's ``Demo``): points (T, p) and its obstacles."""

    def __init__(
        self, points: NDArray[np.float64], positions: NDArray[np.float64], classes: list[str]
    ) -> None: ...
    @property
    def points(self) -> NDArray[np.float64]: ...
    @property
    def n_obstacles(self) -> int: ...

class TaskParams:
    """The task's settings (the core's ``TaskParams``); an argument left out keeps the core's
    default (``TaskParams()`` shows them all)."""

    def __init__(
        self,
        *,
        n_components: int | str | None = None,  # or "auto": chosen by BIC at fit time
        exclude_radius: float | None = None,
        soft_exclusion: bool | None = None,
        n_samples: int | None = None,  # None: the first demo's length
        seed: int | None = None,
        dmp: DmpParams | None = None,  # None: the form the demos support best
        mpc: Mpc | None = None,
        classes: list[str] | None = None,  # None: every class in the demos
        n_starts: int | None = None,
        max_iter: int | None = None,
        n_threads: int | None = None,  # None: all cores
        refine_rounds: int | None = None,
    ) -> None: ...
    @property
    def n_components(self) -> int | str: ...
    @property
    def exclude_radius(self) -> float: ...
    @property
    def soft_exclusion(self) -> bool: ...
    @property
    def n_samples(self) -> int | None: ...
    @property
    def seed(self) -> int: ...
    @property
    def dmp(self) -> DmpParams | None: ...
    @property
    def mpc(self) -> Mpc: ...
    @property
    def classes(self) -> list[str] | None: ...
    @property
    def n_starts(self) -> int: ...
    @property
    def max_iter(self) -> int: ...
    @property
    def n_threads(self) -> int | None: ...
    @property
    def refine_rounds(self) -> int: ...
    def mpc_args(self) -> dict: ...  # lfd.MPC's arguments

def task_fit(
    demos: list[Demo],
    params: TaskParams,
    *,
    callback: Callable[[int, float], object] | None = None,  # True stops; an exception aborts
    orientations: list[np.ndarray] | None = None,  # one (T_d, 4) per demo: the pose tier
) -> TaskModelCore: ...

class TaskModelCore:
    """A fitted task model (the core behind lfd.TaskModel); built by ``task_fit`` or ``from_json``."""

    def nominal(self) -> np.ndarray: ...  # (T, p)
    def nominal_cov(self) -> np.ndarray: ...  # (T, p, p)
    def start(self) -> np.ndarray: ...
    def goal(self) -> np.ndarray: ...
    def dim(self) -> int: ...
    def n_samples(self) -> int: ...
    def reward(self) -> Reward: ...  # classes in theta's order
    def mixture(self) -> Mixture: ...
    def dmp(self) -> DmpModel: ...
    def report(self) -> IocReport: ...  # of the fit, or as read from the model file
    def has_pose(self) -> bool: ...  # the orientation tier (fitted with orientations)
    def start_rule(self) -> str: ...  # "perturbation" or "frame" (chosen at fit time)
    def offset_bound(self) -> float | None: ...  # the plans' offset bound (None: unbounded)
    def hold_failure(self) -> str | None: ...  # why the reward cannot hold the path, if it cannot
    def planning_mpc_args(self) -> dict: ...  # lfd.MPC's arguments, offsets within offset_bound
    def params(self) -> TaskParams: ...  # the settings it was fitted with
    def bic(self) -> dict[int, float] | None: ...  # n_components="auto": BIC per K tried
    def coverage(self) -> tuple[np.ndarray, np.ndarray] | None: ...  # demos' starts, goals (D, p)
    def peaks(self) -> tuple[float, float] | None: ...  # demos' peak speed, accel (unit duration)
    def pose_nominal(self) -> np.ndarray | None: ...  # (T, 4) unit quaternions
    def pose_nominal_cov(self) -> np.ndarray | None: ...  # (T, 3, 3), rad^2
    def reproduce_orientations(
        self,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        duration: float | None = None,
        via_times: np.ndarray | None = None,
        via_orientations: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...  # q (T, 4), omega (T, 3), t (T,)
    def nominal_for(
        self,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        via_times: np.ndarray | None = None,  # (k,), strictly inside (0, 1), increasing
        via_points: np.ndarray | None = None,  # (k, p)
    ) -> np.ndarray: ...
    def nominal_band(self, via_times: list[float] | None = None) -> np.ndarray | None: ...  # (T, p, p)
    def shrinkage(self) -> float | None: ...  # None: a model file without conditioning
    def reproduce(
        self,
        start: np.ndarray | None,
        goal: np.ndarray | None,
        positions: np.ndarray,
        classes: list[str],
        via_times: np.ndarray | None = None,
        via_points: np.ndarray | None = None,
    ) -> Plan: ...
    def reproduce_batch(
        self,
        starts: np.ndarray,
        goals: np.ndarray,
        environments: list[tuple[np.ndarray, list[str]]],
        n_threads: int | None = None,
    ) -> list[Plan]: ...
    def score(
        self, demos: list[Demo], goals: np.ndarray | None = None, start: str = "nominal"
    ) -> Scores: ...  # mse_r, mse_av, pr per demo
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str, expect_classes: list[str] | None = None) -> TaskModelCore: ...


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
