"""Layer: foundation.  Size guards: refuse a problem whose arrays would not fit, before allocating them.

The limit is the available physical memory (``os.sysconf``; on platforms without it, no limit),
or the smaller ``HBCORE_MAX_MEMORY`` environment value in bytes (``"2e9"``, say).  The check is
an estimate made before the allocation: it turns what would be a raw ``MemoryError`` (or a
machine swapping for minutes) into a :class:`~hbcore.DeclarationError` that names the
argument, its value and the memory it would need.
"""

import os

from .errors import DeclarationError

__all__ = ["limit_bytes", "require", "format_bytes"]


def limit_bytes():
    """Bytes a single problem may allocate: available memory, capped by ``HBCORE_MAX_MEMORY``."""
    limit = float("inf")
    try:
        limit = float(os.sysconf("SC_AVPHYS_PAGES")) * float(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not on every platform
        pass
    env = os.environ.get("HBCORE_MAX_MEMORY")
    if env:
        try:
            cap = float(env)
        except ValueError:
            raise DeclarationError(
                f"environment variable HBCORE_MAX_MEMORY = {env!r} must be a number of bytes (e.g. '2e9')."
            ) from None
        limit = min(limit, cap)
    return limit


def format_bytes(n):
    """``n`` bytes in the largest fitting unit, e.g. ``'7.2 GB'``."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def require(nbytes, what, fix):
    """Raise :class:`DeclarationError` if ``nbytes`` exceeds :func:`limit_bytes`.

    Parameters
    ----------
    nbytes : float
        Estimated allocation.
    what : str
        The argument and value responsible, and what the bytes are for.
    fix : str
        What the caller can change.
    """
    limit = limit_bytes()
    if nbytes > limit:
        raise DeclarationError(
            f"{what} needs about {format_bytes(nbytes)}, more than the {format_bytes(limit)} available "
            f"(available memory, or HBCORE_MAX_MEMORY); {fix}"
        )
