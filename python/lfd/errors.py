"""lfd's exception classes.

Bad values and shapes raise the built-in :class:`ValueError` (or :class:`TypeError` for wrong
types), always naming the argument. Numerical failures raise lfd's own classes:

- :class:`LfdError`: base class of lfd's numerical errors.
- :class:`LinAlgError`: a factorisation failed (e.g. a covariance is not positive definite;
  increase ``reg_covar``).
- :class:`ConvergenceError`: an iterative method did not converge or produced non-finite values.

A result to check before a robot runs it warns with :class:`LfdWarning`.

A method that needs a fitted model raises :class:`NotFittedError` (a :class:`ValueError` and an
:class:`AttributeError`, and a :class:`RuntimeError` as :class:`lfd.DMP` raised before) when it
has not been fitted.
"""

from ._core import ConvergenceError, LfdError, LinAlgError

__all__ = ["LfdError", "LinAlgError", "ConvergenceError", "NotFittedError", "LfdWarning"]


class NotFittedError(ValueError, AttributeError, RuntimeError):
    """A method or fitted attribute that needs a fitted model was used before ``fit`` (or ``load``).

    A :class:`ValueError` and an :class:`AttributeError`, as scikit-learn's ``NotFittedError``
    (so ``hasattr(model, "nominal_")`` is ``False`` before the fit), and a :class:`RuntimeError`
    as :class:`lfd.DMP` raised before.
    """


class LfdWarning(UserWarning):
    """A result that lfd computed but that should be checked before a robot runs it.

    Raised (with :func:`warnings.warn`) by :meth:`lfd.TaskModel.reproduce` when a start or goal
    lies far outside what the demonstrations cover, or when a planned path misses its goal.
    Silence it with ``warnings.simplefilter("ignore", lfd.LfdWarning)`` or turn it into an error
    with ``"error"``.
    """
