"""Layer: foundation.  Atomic writers shared by the scenes and the results (``to_csv``): below both, importing neither.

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
import unicodedata

import numpy as np

__all__ = ["atomic_write", "write_csv", "file_stem_problem", "confined_path"]

#: Longest file stem (UTF-8 bytes) a scene, table or figure may have: room for the suffixes
#: (``.manifest.json``) and the temporary prefix within the usual 255-byte file-name limit.
MAX_STEM_BYTES = 200


def file_stem_problem(name):
    """Why ``name`` cannot be a file stem inside an output folder (a phrase), or ``None``.

    Refused: non-strings, empty or padded names, path separators, names starting with ``.``
    (``..``, hidden files such as the run lock), control or format characters, and names
    longer than :data:`MAX_STEM_BYTES` bytes.  Scene and table names become file names, so a
    name that passes cannot leave the folder.
    """
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not name or name != name.strip():
        return "must be a non-empty string without leading or trailing spaces"
    if "/" in name or "\\" in name or (os.altsep and os.altsep in name) or os.sep in name:
        return "must not contain a path separator (it names a file inside the output folder)"
    if name.startswith("."):
        return "must not start with '.' (no '..', no hidden files)"
    if any(unicodedata.category(c) in ("Cc", "Cf", "Cs", "Zl", "Zp") for c in name):
        return "must not contain control or format characters"
    if len(name.encode("utf-8", "surrogatepass")) > MAX_STEM_BYTES:
        return f"is longer than {MAX_STEM_BYTES} bytes"
    return None


def confined_path(folder, stem, suffix, what="file name"):
    """``folder/<stem><suffix>`` after checking that it stays inside ``folder`` (resolved, symlinks too).

    Raises
    ------
    OutputError
        Naming ``what``, the stem and the folder.
    """
    from .errors import OutputError

    problem = file_stem_problem(stem)
    if problem is None:
        root = os.path.realpath(folder)
        path = os.path.realpath(os.path.join(root, stem + suffix))
        if os.path.dirname(path) == root:
            return path
        problem = "resolves outside the output folder"
    raise OutputError(f"{what} {stem!r} {problem}; nothing was written.")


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
