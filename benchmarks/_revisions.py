"""Run one recording function on an older revision of the tree and on this one (the compare scripts)."""

import os
import pickle
import subprocess
import tempfile

__all__ = ["old_and_new", "extract"]


def extract(root, rev, paths, into):
    """``paths`` of revision ``rev`` of the repository at ``root`` (a ``git archive``) extracted
    into the folder ``into`` (made if missing); returns ``into``."""
    os.makedirs(into, exist_ok=True)
    archive = subprocess.run(["git", "-C", root, "archive", rev, *paths], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", into], input=archive, check=True)
    return into


def old_and_new(root, old, child, paths):
    """``(before, after)``: what ``child(tree, out_pickle)`` recorded on ``paths`` of revision ``old``
    (a ``git archive`` into a temporary folder) and on the tree at ``root``."""
    with tempfile.TemporaryDirectory(prefix="hbcore_old_") as tmp:
        child(extract(root, old, paths, tmp), os.path.join(tmp, "old.pkl"))
        child(root, os.path.join(tmp, "new.pkl"))
        with open(os.path.join(tmp, "old.pkl"), "rb") as fh:
            before = pickle.load(fh)
        with open(os.path.join(tmp, "new.pkl"), "rb") as fh:
            after = pickle.load(fh)
    return before, after


def command_line(doc, default_old, record, main, *, what="revision to compare against"):
    """The scripts' command line: ``--old REV`` (default ``default_old``) runs ``main(REV)``; the hidden
    ``--record OUT`` (how :func:`old_and_new`'s children are started) runs ``record(OUT)``."""
    import argparse

    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--old", default=default_old, help=f"{what} (default {default_old})")
    parser.add_argument("--record", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.record:
        record(args.record)
    else:
        main(args.old)
