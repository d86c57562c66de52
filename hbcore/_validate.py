"""Layer: foundation.  Boundary validators shared by the public constructors.

Each validator returns the cleaned value or raises :class:`~hbcore.errors.ArgumentError` (a
``ValueError``) / :class:`~hbcore.errors.ArgumentTypeError` (a ``TypeError``) with a message that
quotes the argument name in backticks, repeats the value received and says what is allowed.
"""

import numbers
import warnings

import numpy as np

from .errors import ArgumentError, ArgumentTypeError

#: Largest excitation frequency accepted: ``(nΩ)²`` must stay far from the float range (1.8e308).
MAX_FREQUENCY = 1e100


def positive_int(name, value, *, minimum=1):
    """Return ``value`` as an ``int`` >= ``minimum``; reject bools, floats with a fraction, NaN."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, float, np.floating)):
        raise ArgumentTypeError(f"`{name}` must be an integer >= {minimum}, got {value!r}.")
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value) or value != int(value):
            raise ArgumentError(f"`{name}` must be an integer >= {minimum}, got {value!r}.")
    value = int(value)
    if value < minimum:
        raise ArgumentError(f"`{name}` must be an integer >= {minimum}, got {value}.")
    return value


def finite_float(name, value, *, minimum=None, maximum=None, strict_minimum=False):
    """Return ``value`` as a finite float inside the given bounds."""
    if isinstance(value, (str, bytes, bool, np.bool_)):  # float("1e3") would parse text; numbers only
        raise ArgumentTypeError(f"`{name}` must be a real number, got {value!r}.")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ArgumentTypeError(f"`{name}` must be a real number, got {value!r}.") from None
    if not np.isfinite(out):
        raise ArgumentError(f"`{name}` must be finite, got {value!r}.")
    if minimum is not None:
        if strict_minimum and out <= minimum:
            raise ArgumentError(f"`{name}` must be > {minimum}, got {out}.")
        if not strict_minimum and out < minimum:
            raise ArgumentError(f"`{name}` must be >= {minimum}, got {out}.")
    if maximum is not None and out > maximum:
        raise ArgumentError(f"`{name}` must be <= {maximum}, got {out}.")
    return out


def finite_array(name, value, *, ndim=None, shape=None):
    """Return ``value`` as a float ndarray, checking finiteness and (optionally) shape."""
    if value is None or isinstance(value, (str, bytes)):
        raise ArgumentTypeError(f"`{name}` must be an array of real numbers, got {value!r}.")
    try:
        is_complex = np.iscomplexobj(value)
    except (TypeError, ValueError):  # ragged lists and the like: asarray below says so
        is_complex = False
    if is_complex:  # asarray(..., float) would drop the imaginary part silently
        raise ArgumentTypeError(f"`{name}` must be real, got a complex value {value!r}.")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ArgumentTypeError(f"`{name}` must be an array of real numbers, got {value!r}.") from None
    if ndim is not None and arr.ndim != ndim:
        raise ArgumentError(f"`{name}` must be {ndim}-dimensional, got shape {arr.shape}.")
    if shape is not None and arr.shape != tuple(shape):
        raise ArgumentError(f"`{name}` must have shape {tuple(shape)}, got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"`{name}` must contain only finite values, got {value!r}.")
    return arr


def flag(name, value):
    """Return ``value`` as a ``bool``; only ``True``/``False`` (numpy bools too) are accepted.

    A string such as ``'no'`` is truthy: taking it as a flag would silently do the opposite.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ArgumentTypeError(f"`{name}` must be True or False, got {value!r}.")


def progress(name, value):
    """Return ``value`` if it is a progress switch: ``True``, ``False``, ``None``, ``'log'`` or ``progress(done, total)``."""
    if value is None or isinstance(value, (bool, np.bool_)) or callable(value) or (isinstance(value, str) and value == "log"):
        return value
    raise ArgumentTypeError(f"`{name}` must be True, False, None, 'log' or a callable progress(done, total), got {value!r}.")


def optional_callable(name, value, signature):
    """Return ``value`` if it is ``None`` or callable; ``signature`` (e.g. ``'callback(i, solution)'``) is quoted."""
    if value is None or callable(value):
        return value
    raise ArgumentTypeError(f"`{name}` must be None or a callable {signature}, got {value!r}.")


def executor(name, value):
    """Return ``value`` if it is ``None`` or an executor (anything with ``submit``)."""
    if value is None or callable(getattr(value, "submit", None)):
        return value
    raise ArgumentTypeError(f"`{name}` must be None or a concurrent.futures.Executor (with submit()), got {value!r}.")


def one_of(name, value, choices):
    """Return ``value`` if it is one of ``choices``, else raise naming the choices."""
    try:
        known = value in choices
    except TypeError:  # unhashable (a list, a dict): certainly not one of the choices
        known = False
    if not known:
        raise ArgumentError(f"`{name}` must be one of {sorted(choices)!r}, got {value!r}.")
    return value


def frequency(name, value):
    """Return ``value`` as an excitation frequency: a finite float with ``0 < Ω <= MAX_FREQUENCY``."""
    out = finite_float(name, value, minimum=0.0, strict_minimum=True)
    if out > MAX_FREQUENCY:
        raise ArgumentError(f"`{name}` must be <= {MAX_FREQUENCY:g} (the dynamic stiffness (nΩ)²M would overflow), got {out!r}.")
    return out


def frequencies(name, values):
    """Return ``values`` as a non-empty 1-D float array of frequencies ``0 < Ω <= MAX_FREQUENCY``."""
    if values is None or isinstance(values, (str, bytes)):
        raise ArgumentTypeError(f"`{name}` must be a 1-D array of frequencies, got {values!r}.")
    arr = finite_array(name, values, ndim=1)
    if arr.size == 0:
        raise ArgumentError(f"`{name}` must contain at least one frequency.")
    if np.any(arr <= 0):
        raise ArgumentError(f"`{name}` must be > 0, got min {arr.min()!r}.")
    if np.any(arr > MAX_FREQUENCY):
        raise ArgumentError(f"`{name}` must be <= {MAX_FREQUENCY:g} (the dynamic stiffness would overflow), got max {arr.max()!r}.")
    return arr


def renamed(new_name, new, old_name, old):
    """The value of a keyword given under its one spelling ``new_name`` or its old ``old_name``.

    The old spelling still works for this release, with a :class:`DeprecationWarning` naming the
    new one; giving both is an error.  Returns ``new`` when ``old`` is ``None``.
    """
    if old is None:
        return new
    if new is not None:
        raise ArgumentError(f"`{old_name}` is the old spelling of `{new_name}`: give `{new_name}` only, got both.")
    warnings.warn(f"`{old_name}=` is the old spelling of `{new_name}=` (same meaning); use `{new_name}=`.",
                  DeprecationWarning, stacklevel=3)
    return old


def options(name, value, cls):
    """``value`` or a default ``cls()`` when ``None``; any other type is refused, naming ``name``.

    The one check of an options keyword (``newton=`` a :class:`~hbcore.Newton`, ``arclength=`` a
    :class:`~hbcore.PseudoArclength`), so every entry point refuses a wrong one alike.
    """
    if value is None:
        return cls()
    if not isinstance(value, cls):
        raise ArgumentTypeError(f"`{name}` must be an hbcore.{cls.__name__} options object, got {value!r}.")
    return value
