"""Type stubs of the compiled extension module ``lfd._core`` (hand-written)."""

import numpy as np

__version__: str

class LfdError(Exception): ...
class LinAlgError(LfdError): ...
class ConvergenceError(LfdError): ...

# ---- gmm / gmr -------------------------------------------------------------


# ---- dmp -------------------------------------------------------------------

def dmp_check_params(
    *, n_basis: int, formulation: str, alpha_z: float, beta_z: float, alpha_s: float, overlap: float,
    widths: list[float] | None, integrator: str, substeps: int, regression: str, ridge: float,
) -> None: ...
def dmp_fit(
    path: np.ndarray, dt: float,
    velocities: np.ndarray | None = None, accelerations: np.ndarray | None = None,
    *, n_basis: int, formulation: str, alpha_z: float, beta_z: float, alpha_s: float, overlap: float,
    widths: list[float] | None, integrator: str, substeps: int, regression: str, ridge: float,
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
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...  # y, yd, ydd (n, d); t (n,)
    def rollout_batch(
        self, starts: np.ndarray, goals: np.ndarray,
        duration: float | None = None, n_steps: int | None = None, t_end: float | None = None,
        start_velocity: np.ndarray | None = None, n_threads: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...  # Y, YD, YDD (b, n, d); t (n,)
    def forcing(self, s: np.ndarray) -> np.ndarray: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> DmpModel: ...


# ---- reward / mpc ----------------------------------------------------------


# ---- ioc -------------------------------------------------------------------


# ---- task / io -------------------------------------------------------------

