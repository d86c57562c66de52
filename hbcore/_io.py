"""Atomic writers shared by the scenes and the results (``to_csv``): below both, importing neither.

A file is written to a temporary file in the same folder and renamed into place, so an
interrupted write never leaves half a file or destroys an earlier one; it gets the mode
``0666 & ~umask`` (0644 under the usual umask 022), like any file the user creates.
:mod:`hbcore.scenes` re-exports :func:`atomic_write` and :func:`write_csv` (their public home).
"""

import csv
import io
import math
import os
import tempfile

import numpy as np

__all__ = ["atomic_write", "write_csv"]


def _umask():
    """The process umask, read without changing it where the OS allows (Linux ``/proc``)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: swap and restore (not thread-safe, but brief)
    os.umask(mask)
    return mask


def atomic_write(path, data):
    """Write ``data`` (bytes or str) to ``path`` through a temporary file and ``os.replace``.

    The file gets the mode ``0666 & ~umask`` (as ``open`` would give it), not the 0600 of a
    temporary file.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:  # KeyboardInterrupt included: never leave the temporary behind
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _cell(value):
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if math.isfinite(value) else ("nan" if math.isnan(value) else str(float(value)))
    if isinstance(value, (list, tuple, np.ndarray)):
        return " ".join(_cell(v) for v in np.ravel(value))
    return str(value)


def write_csv(path, rows, columns=None):
    """Write a tidy CSV: one dict per row; columns default to the union of keys in first-seen order."""
    if columns is None:
        columns = []
        for row in rows:
            for key in row:
                if key not in columns:
                    columns.append(key)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c, "")) for c in columns])
    return atomic_write(path, buf.getvalue())
