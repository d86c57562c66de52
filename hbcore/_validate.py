"""Boundary validators shared by the public constructors.

Each validator returns the cleaned value or raises ``ValueError``/``TypeError`` with a
message that quotes the argument name in backticks, repeats the value received and says
what is allowed.
"""

import numbers

import numpy as np


def positive_int(name, value, *, minimum=1):
    """Return ``value`` as an ``int`` >= ``minimum``; reject bools, floats with a fraction, NaN."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, float, np.floating)):
        raise TypeError(f"`{name}` must be an integer >= {minimum}, got {value!r}.")
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value) or value != int(value):
            raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}.")
    value = int(value)
    if value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value}.")
    return value


def finite_float(name, value, *, minimum=None, maximum=None, strict_minimum=False):
    """Return ``value`` as a finite float inside the given bounds."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"`{name}` must be a real number, got {value!r}.") from None
    if not np.isfinite(out):
        raise ValueError(f"`{name}` must be finite, got {value!r}.")
    if minimum is not None:
        if strict_minimum and out <= minimum:
            raise ValueError(f"`{name}` must be > {minimum}, got {out}.")
        if not strict_minimum and out < minimum:
            raise ValueError(f"`{name}` must be >= {minimum}, got {out}.")
    if maximum is not None and out > maximum:
        raise ValueError(f"`{name}` must be <= {maximum}, got {out}.")
    return out


def finite_array(name, value, *, ndim=None, shape=None):
    """Return ``value`` as a float ndarray, checking finiteness and (optionally) shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"`{name}` must be an array of real numbers, got {value!r}.") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"`{name}` must be {ndim}-dimensional, got shape {arr.shape}.")
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f"`{name}` must have shape {tuple(shape)}, got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must contain only finite values, got {value!r}.")
    return arr


def one_of(name, value, choices):
    """Return ``value`` if it is one of ``choices``, else raise naming the choices."""
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {sorted(choices)!r}, got {value!r}.")
    return value
