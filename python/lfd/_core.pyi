"""Type stubs of the compiled extension module ``lfd._core`` (hand-written)."""

from typing import Any

import numpy as np

__version__: str

class LfdError(Exception): ...
class LinAlgError(LfdError): ...
class ConvergenceError(LfdError): ...

# ---- gmm / gmr -------------------------------------------------------------


# ---- dmp -------------------------------------------------------------------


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


# ---- task / io -------------------------------------------------------------

