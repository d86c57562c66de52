"""Compare two output folders of the main job (`hbcore run --out A`, `--out B`): every CSV column and every number of every scene's JSON.

Text columns must be equal; numbers are reported by their largest absolute and relative
difference, per file and column.  Left out: the work counters and provenance that are not
results (``time_s``, ``iterations``, ``solver`` in the tables; the JSON's ``timings``, ``run_id``,
``versions``, ``files``, ``pool`` and every ``time_s``/``wall_time_s``/``hbm_time_s``).  The
figures are drawn from these tables (their data is the CSVs').

    python benchmarks/compare_main_job.py OLD_DIR NEW_DIR        # exit status 1 when text differs

``--tolerance REL`` also fails on a number whose relative difference exceeds REL.
"""

import csv
import json
import math
import os
import sys

#: columns that are not results: work counters, and where a time-domain row came from
NOT_RESULTS = {"time_s", "iterations", "solver"}
#: JSON keys that are not results (run bookkeeping, timings, what the pool chose)
NOT_RESULTS_JSON = {"timings", "run_id", "versions", "files", "pool", "time_s", "wall_time_s", "hbm_time_s",
                    "started", "finished", "elapsed_s", "iterations", "solver"}


def _number(x):
    if isinstance(x, bool):
        return None
    if isinstance(x, (int, float)):
        return float(x)
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


class Diff:
    """Largest differences by (file, column) and the text that differs."""

    def __init__(self):
        self.worst, self.text = {}, {}

    def value(self, where, va, vb):
        if va == vb:
            return
        fa, fb = _number(va), _number(vb)
        if fa is None or fb is None:
            self.text.setdefault(where, (va, vb))
        elif not (math.isnan(fa) and math.isnan(fb)):
            d = abs(fa - fb)
            w = self.worst.get(where, (0.0, 0.0))
            self.worst[where] = (max(w[0], d), max(w[1], d / max(abs(fa), 1e-300)))


def compare_csv(path_a, path_b, diff, name):
    with open(path_a) as fa, open(path_b) as fb:
        a, b = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    if len(a) != len(b):
        diff.text[(name, "rows")] = (len(a), len(b))
        return len(a)
    for ra, rb in zip(a, b):
        if set(ra) != set(rb):
            diff.text[(name, "columns")] = (sorted(ra), sorted(rb))
        for k, va in ra.items():
            if k not in NOT_RESULTS:
                diff.value((name, k), va, rb.get(k))
    return len(a)


def _walk(a, b, path, diff, name):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in NOT_RESULTS_JSON:
                continue
            if k not in a or k not in b:
                diff.text[(name, path + "." + k)] = ("present" if k in a else "absent", "present" if k in b else "absent")
            else:
                _walk(a[k], b[k], path + "." + k, diff, name)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diff.text[(name, path + "[]")] = (len(a), len(b))
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, path + "[]", diff, name)  # one entry per list, not per item
    else:
        diff.value((name, path), a, b)


def compare_json(path_a, path_b, diff, name):
    with open(path_a) as fa, open(path_b) as fb:
        _walk(json.load(fa), json.load(fb), "", diff, name)


def compare(old, new, log=print):
    """Print the differences of every CSV and scene JSON in both folders; returns the :class:`Diff`."""
    diff = Diff()
    names = sorted(f for f in os.listdir(old) if f.endswith(".csv") or (f.endswith(".json")
                                                                          and not f.endswith(".manifest.json")))
    for name in names:
        if not os.path.exists(os.path.join(new, name)):
            diff.text[(name, "file")] = ("present", "absent")
            continue
        pa, pb = os.path.join(old, name), os.path.join(new, name)
        rows = compare_csv(pa, pb, diff, name) if name.endswith(".csv") else compare_json(pa, pb, diff, name)
        cols = {k: v for (f, k), v in diff.worst.items() if f == name}
        texts = {k: v for (f, k), v in diff.text.items() if f == name}
        nums = ", ".join(f"{k} {d:.1e} (rel {r:.1e})" for k, (d, r) in sorted(cols.items())) or "all equal"
        head = f"{rows} rows; " if rows is not None else ""
        log(f"  {name}: {head}text {'differs in ' + ', '.join(sorted(texts)) if texts else 'equal'}; numbers: {nums}")
        for k, (va, vb) in sorted(texts.items()):
            log(f"      {k}: {str(va)[:80]!r} -> {str(vb)[:80]!r}")
    return diff


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--tolerance", type=float, default=None, help="fail on a relative difference above this")
    args = parser.parse_args()
    d = compare(args.old, args.new)
    worst = max((r for _, r in d.worst.values()), default=0.0)
    print(f"largest relative difference of a number: {worst:.2e}; text differences: {len(d.text)}")
    sys.exit(1 if d.text or (args.tolerance is not None and worst > args.tolerance) else 0)
