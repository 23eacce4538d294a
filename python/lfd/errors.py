"""lfd's exception classes.

Bad values and shapes raise the built-in :class:`ValueError` (or :class:`TypeError` for wrong
types), always naming the argument. Numerical failures raise lfd's own classes:

- :class:`LfdError`: base class of lfd's numerical errors.
- :class:`LinAlgError`: a factorisation failed (e.g. a covariance is not positive definite;
  increase ``reg_covar``).
- :class:`ConvergenceError`: an iterative method did not converge or produced non-finite values.

A result to check before a robot runs it warns with :class:`LfdWarning`.

A method or fitted attribute (``name_``) that needs a fitted model raises :class:`NotFittedError` when it
has not been fitted. As scikit-learn's, it is both a :class:`ValueError` and an :class:`AttributeError` (so
``hasattr(model, "reward_")`` is False before ``fit``), and also a :class:`RuntimeError`, as
:class:`lfd.DMP` raised before.
"""

from ._core import ConvergenceError, LfdError, LinAlgError

__all__ = ["LfdError", "LinAlgError", "ConvergenceError", "NotFittedError", "LfdWarning"]


class NotFittedError(ValueError, AttributeError, RuntimeError):
    """A method that needs a fitted model was called before ``fit`` (or ``load``)."""



class LfdWarning(UserWarning):
    """A result that lfd computed but that should be checked before a robot runs it.

    Raised (with :func:`warnings.warn`) by :meth:`lfd.TaskModel.reproduce` when a start or goal
    lies far outside what the demonstrations cover, or when a planned path misses its goal.
    Silence it with ``warnings.simplefilter("ignore", lfd.LfdWarning)`` or turn it into an error
    with ``"error"``.
    """
