"""The slowest law of at most MAX_LENGTH characters to declare (issue 24: under a second, or refused).

Declares hostile laws of families the audit found (high powers of sums, products of such powers,
nested powers, long sums of powers, powers under functions, huge exact integers) grown to the
longest string ``hbcore._parse.MAX_LENGTH`` allows, plus ``--random N`` random expressions of
the law grammar padded to that length, each in a fresh subprocess with a wall-time cap
(``--cap``, default 30 s: on the old code the families took minutes).  Prints one line per law
(seconds, accepted or the error class, the law's head) and the worst.

    python benchmarks/bench_declaration.py              # families + 40 random laws
    python benchmarks/bench_declaration.py --random 200 --seed 3

Timings are wall time on a shared machine: quote ``/proc/loadavg`` beside them.
"""

import argparse
import json
import os
import random
import subprocess
import sys
import time

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
import hbcore
law, params, kw = json.loads(sys.stdin.read())
t0, c0 = time.perf_counter(), time.process_time()
try:
    hbcore.Nonlinearity(law, params=params, **kw)
    status = "accepted"
except hbcore.HBError as exc:
    status = type(exc).__name__ + ": " + str(exc)[:90]
except Exception as exc:
    status = "RAW " + type(exc).__name__ + ": " + str(exc)[:90]
print(json.dumps([time.perf_counter() - t0, time.process_time() - c0, status]))
"""


def _too_large(law, params):
    """Is ``law`` refused by the work budget (``hbcore._parse.MAX_WORK``)?  Parsed here, in-process."""
    import sympy

    from hbcore._parse import CONSTANTS, OMEGA, PHI, V, X, parse_law
    from hbcore.errors import DeclarationError

    symbols = {"x": X, "v": V, "phi": PHI, "omega": OMEGA, **{k: sympy.Symbol(k, real=True) for k in params}}
    try:
        parse_law("expression", law, symbols)
    except DeclarationError as exc:
        return "too large to declare" in str(exc)
    return False


def _grow(make, limit, params=None):
    """The largest ``make(n)`` (n = 1, 2, ...) of at most ``limit`` characters, and, when the work
    budget refuses that one, also the largest one it still accepts (the slowest accepted law)."""
    n = 1
    while len(make(n + 1)) <= limit and n < 100000:
        n += 1
    out = [make(n)]
    if params is not None and _too_large(make(n), params):
        lo, hi = 1, n  # the budget grows with n: bisect for the last accepted
        while lo < hi:
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if not _too_large(make(mid), params) else (lo, mid - 1)
        out.append(make(lo))
    return out


def families(limit):
    """Hand-made hostile laws: the audit's four, then families grown to ``limit`` characters."""
    out = [
        ("(x+v+1)**1000", {}, {}),
        ("(x+1)**1000*(v+1)**1000", {}, {}),
        ("(x+v+1)**300", {}, {}),
        ("(x+v+phi+1)**40", {}, {}),
        ("(x+v+1)**43", {}, {}),  # 990 terms: the largest power of a three-term sum under MAX_TERMS
        ("(x+v+phi+omega+1)**7*(x+v+phi+omega+2)**7", {}, {}),
        ("10**999*10**999*10**999*10**999*10**999", {}, {}),
    ]
    grown = [
        (lambda n: "*".join(["(x+v+phi+omega+k+c+1)**1000"] * n), {"k": 1.0, "c": 0.5}, {}),
        (lambda n: "+".join(f"(x+{i}*v+1)**1000" for i in range(1, n + 1)), {}, {}),
        (lambda n: "(" * n + "x+v+1" + ")**1000+1" * n, {}, {}),
        (lambda n: "(" * n + "x+v" + ")**3" * n, {}, {}),
        (lambda n: "*".join(f"(x+v+{i})**1000" for i in range(1, n + 1)), {}, {}),
        (lambda n: "*".join(f"(x+{i})" for i in range(1, n + 1)), {}, {}),
        (lambda n: "+".join(f"sin(x+{i})**1000" for i in range(1, n + 1)), {}, {}),
        (lambda n: "+".join(f"tanh((v+{i})/eps)*(x+omega)**7" for i in range(1, n + 1)), {"eps": 1e-3}, {}),
        (lambda n: "tanh(" * n + "v/eps" + ")" * n, {"eps": 1e-3}, {}),
        (lambda n: "+".join(f"sign(v+{i})*(x+1)**1000" for i in range(n)), {}, {"regularize": "tanh", "eps": 1e-3}),
        (lambda n: "Abs((x+v+1)**1000" + "+x" * n + ")", {}, {"regularize": "sqrt", "eps": 1e-3}),
        (lambda n: "(" + "+".join(f"x**{i}" for i in range(1, n + 1)) + ")**1000", {}, {}),
        (lambda n: "(x+v+1)**1000*" * n + "1", {}, {}),
        (lambda n: "9" * n, {}, {}),
        (lambda n: "(" + "*".join(["999999999"] * n) + ")**2", {}, {}),
        (lambda n: "exp(" * n + "x" + ")" * n, {}, {}),
        (lambda n: "+".join(f"(x+v+1)**{1000 - i}" for i in range(n)), {}, {}),
        (lambda n: "+".join(f"atan2(x+{i}, v*omega+1)*exp(-x**2)" for i in range(n)), {}, {}),
    ]
    for make, params, kw in grown:
        out += [(law, params, kw) for law in _grow(make, limit, params)]
    return [(law, params, kw) for law, params, kw in out if len(law) <= limit]


def random_law(rng, limit):
    """A random law of the grammar, padded to about ``limit`` characters by a sum of such laws."""
    def term(depth):
        r = rng.random()
        if depth > 5 or r < 0.25:
            return rng.choice(["x", "v", "phi", "omega", "k", str(rng.randint(1, 9)), f"{rng.random():.3f}"])
        if r < 0.45:
            return f"({term(depth + 1)}{rng.choice('+-*')}{term(depth + 1)})"
        if r < 0.65:
            return f"({term(depth + 1)})**{rng.choice([2, 3, 7, 50, 300, 1000])}"
        if r < 0.85:
            return f"{rng.choice(['sin', 'cos', 'tanh', 'exp', 'atan', 'sqrt'])}({term(depth + 1)})"
        return f"({term(depth + 1)})/({term(depth + 1)}+2)"
    parts = []
    while True:
        t = term(0)
        if len("+".join(parts + [t])) > limit:
            return "+".join(parts) or "x"
        parts.append(t)


def run_one(law, params, kw, cap, hashseed=0):
    """``(wall s, CPU s, status)`` of declaring one law in a fresh interpreter (hbcore imported first).

    ``hashseed`` is the child's ``PYTHONHASHSEED``: sympy's assumption queries run in an order
    that depends on it, and some orders are much slower (seen: 0.1 s vs 4 s for one law).
    """
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONHASHSEED=str(hashseed))
    try:
        r = subprocess.run([sys.executable, "-c", CHILD], input=json.dumps([law, params, kw]), text=True,
                           capture_output=True, timeout=cap + 30, env=env)
        if r.returncode != 0:
            return float("nan"), float("nan"), "CRASH " + r.stderr.strip().splitlines()[-1][:90]
        return tuple(json.loads(r.stdout.strip().splitlines()[-1]))
    except subprocess.TimeoutExpired:
        return cap, cap, f"TIMEOUT (> {cap} s)"


def main(argv=None):
    from hbcore._parse import MAX_LENGTH

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--random", type=int, default=40, help="random laws besides the families")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--hashseeds", type=int, default=3, help="PYTHONHASHSEED values per law (the worst is kept)")
    p.add_argument("--cap", type=float, default=30.0, help="wall-time cap per law (s; on the old code the families took minutes)")
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    laws = [("family", *f) for f in families(MAX_LENGTH)]
    laws += [("random", random_law(rng, MAX_LENGTH), {"k": 1.3}, {}) for _ in range(args.random)]
    with open("/proc/loadavg") as fh:
        print(f"MAX_LENGTH = {MAX_LENGTH}; load {fh.read().split()[:3]}")
    results = []
    for kind, law, params, kw in laws:
        wall, cpu, status = max((run_one(law, params, kw, args.cap, h) for h in range(args.hashseeds)),
                                key=lambda r: r[1])
        results.append((wall, cpu, status, law, kind))
        print(f"{wall:8.3f} s wall {cpu:7.3f} s CPU  {kind:6s} {len(law):5d} ch  {status[:44]:44s}  {law[:44]}")
    for label, pick in (("slowest law", results), ("slowest accepted law", [r for r in results if r[2] == "accepted"]),
                        ("slowest refused law", [r for r in results if r[2] != "accepted"])):
        if pick:
            w = max(pick, key=lambda r: r[1])
            print(f"{label}: {w[0]:.3f} s wall, {w[1]:.3f} s CPU ({w[4]}, {len(w[3])} characters, {w[2][:70]}): {w[3][:100]}")
    with open("/proc/loadavg") as fh:
        print(f"load at the end {fh.read().split()[:3]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
