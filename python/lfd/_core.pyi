"""Type stubs of the compiled extension module ``lfd._core`` (hand-written)."""


__version__: str

class LfdError(Exception): ...
class LinAlgError(LfdError): ...
class ConvergenceError(LfdError): ...

# ---- gmm / gmr -------------------------------------------------------------


# ---- dmp -------------------------------------------------------------------


# ---- reward / mpc ----------------------------------------------------------


# ---- ioc -------------------------------------------------------------------


# ---- task / io -------------------------------------------------------------

