"""Do the laws of the tests, examples and plugins compile to the same numbers in two trees?

Issue 24 bounded the cost of declaring a law (no ``as_poly`` expansion beyond a size, digit
limits, a whitelist for sympy objects, NFKC parameter names).  This check shows that no
legitimate law changed its compiled result.  It collects

* every ``Nonlinearity(...)`` / ``Nonlinearity.product(...)`` call in ``tests/``, ``examples/``
  and ``plugins/`` whose arguments are literals (strings, numbers, dicts, lists), and
* every ``Nonlinearity`` inside the systems of the registered models (built-ins and plugins, at
  their defaults) and the registered element factories callable without arguments,

declares each with the ``hbcore`` on ``PYTHONPATH``, evaluates the force and its partials
(``evaluate``) at 64 random samples of ``x``, ``v``, ``τ`` and ``Ω``, and records them with the
polynomial degree and the parameter names (or the error class of a refused declaration).

Usage (one dump per tree, then the comparison)::

    PYTHONPATH=/work/main:/work/main/plugins/coulomb_pwm:/work/main/plugins/contact \\
        python benchmarks/check_compiled_laws.py --dump /tmp/laws_main.json
    PYTHONPATH=.:plugins/coulomb_pwm:plugins/contact python benchmarks/check_compiled_laws.py --dump /tmp/laws_new.json
    python benchmarks/check_compiled_laws.py --compare /tmp/laws_main.json /tmp/laws_new.json
"""

import argparse
import ast
import json
import pathlib
import sys
import warnings
import zlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = ("tests", "examples", "plugins")
#: Files of hostile laws by design (declaring them on the old code takes minutes): not "legitimate".
EXCLUDED = ("tests/test_hardening.py",)


def _literal_calls():
    """``[(where, kind, args, kwargs)]`` of the Nonlinearity declarations with literal arguments."""
    out, skipped = [], 0
    for folder in SOURCES:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if str(path.relative_to(ROOT)) in EXCLUDED:
                continue
            try:
                tree = ast.parse(path.read_text(encoding="utf-8"))
            except SyntaxError:
                continue
            for node in ast.walk(tree):
                if not isinstance(node, ast.Call):
                    continue
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if name == "Nonlinearity":
                    kind = "init"
                elif name == "product" and isinstance(f, ast.Attribute) and \
                        getattr(f.value, "attr", getattr(f.value, "id", None)) == "Nonlinearity":
                    kind = "product"
                else:
                    continue
                try:
                    args = [ast.literal_eval(a) for a in node.args]
                    kwargs = {k.arg: ast.literal_eval(k.value) for k in node.keywords if k.arg is not None}
                    if any(k.arg is None for k in node.keywords):
                        raise ValueError
                except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
                    skipped += 1
                    continue
                out.append((f"{path.relative_to(ROOT)}:{node.lineno}", kind, args, kwargs))
    return out, skipped


def _samples(seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.5, 1.5, 64), rng.uniform(-1.5, 1.5, 64), rng.uniform(0, 2 * np.pi, 64), float(rng.uniform(0.3, 2.5))


def _record(nl, seed):
    import hbcore

    x, v, tau, omega = _samples(seed)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = nl.evaluate(x, v, hbcore.SampleGrid(tau, omega))
        except hbcore.HBError as exc:  # undefined at some samples (log, sqrt): keep the error class
            return {"evaluate_error": type(exc).__name__}
        values = {k: (None if getattr(out, k) is None else np.broadcast_to(getattr(out, k), x.shape).tolist())
                  for k in ("force", "d_x", "d_v", "d_omega")}
    compiled = getattr(nl, "_compiled", None)
    from hbcore import _parse

    work = _parse.law_work(nl.expression) if hasattr(_parse, "law_work") else None  # issue 24's budget
    return {"values": values, "params": sorted(nl.params), "degree": getattr(compiled, "degree", None),
            "expression": str(nl.expression), "work": work}


def dump(path):
    import hbcore
    from hbcore import plugins

    records = {}
    calls, skipped = _literal_calls()
    for where, kind, args, kwargs in calls:
        key = f"{where} {kind}{tuple(args)!r}{kwargs!r}"[:400]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                nl = (hbcore.Nonlinearity.product if kind == "product" else hbcore.Nonlinearity)(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - a refused declaration is recorded, compared below
            records[key] = {"declare_error": type(exc).__name__}
            continue
        records[key] = _record(nl, zlib.crc32(key.encode()))  # samples tied to the law, not its position
    registered = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pm = plugins.make_plugin_manager(load_entrypoints=True)
        for name, factory in sorted(plugins.get_registry("models", pm).items()):
            try:
                system = factory()
            except Exception:  # noqa: BLE001 - a model needing arguments
                continue
            for j, nl in enumerate(getattr(system, "nonlinearities", ())):
                if isinstance(nl, hbcore.Nonlinearity):
                    records[f"model {name} [{j}]"] = _record(nl, zlib.crc32(f"{name} {j}".encode()))
                    registered += 1
        for name, factory in sorted(plugins.get_registry("elements", pm).items()):
            try:
                nl = factory()
            except Exception:  # noqa: BLE001
                continue
            if isinstance(nl, hbcore.Nonlinearity):
                records[f"element {name}"] = _record(nl, zlib.crc32(name.encode()))
                registered += 1
    pathlib.Path(path).write_text(json.dumps({"hbcore": hbcore.__file__, "skipped_nonliteral": skipped,
                                              "records": records}, indent=0))
    print(f"{len(records)} laws ({len(calls)} literal declarations, {registered} from registered models and "
          f"elements; {skipped} non-literal calls skipped) -> {path}  [{hbcore.__file__}]")


def compare(a_path, b_path):
    a, b = (json.loads(pathlib.Path(p).read_text()) for p in (a_path, b_path))
    ra, rb = a["records"], b["records"]
    common = sorted(set(ra) & set(rb))
    same = differ = refused_now = refused_before = both_refused = 0
    worst = 0.0
    for key in common:
        x, y = ra[key], rb[key]
        if "declare_error" in x or "declare_error" in y:
            if "declare_error" in x and "declare_error" in y:
                both_refused += 1
            elif "declare_error" in y:
                refused_now += 1
                print(f"NOW REFUSED ({y['declare_error']}): {key}")
            else:
                refused_before += 1
            continue
        if x.get("evaluate_error") or y.get("evaluate_error"):
            ok = x.get("evaluate_error") == y.get("evaluate_error")
        else:
            ok = x["params"] == y["params"] and x["degree"] == y["degree"]
            for k in ("force", "d_x", "d_v", "d_omega"):
                u, w = x["values"][k], y["values"][k]
                if (u is None) != (w is None):
                    ok = False
                elif u is not None:
                    u, w = np.asarray(u, float), np.asarray(w, float)
                    finite = np.isfinite(u) & np.isfinite(w)
                    if not np.array_equal(np.isfinite(u), np.isfinite(w)):
                        ok = False
                    elif finite.any():
                        err = float(np.max(np.abs(u[finite] - w[finite]) / (1 + np.abs(u[finite]))))
                        worst = max(worst, err)
                        ok = ok and err <= 1e-12
        if ok:
            same += 1
        else:
            differ += 1
            print(f"DIFFERS: {key}\n  before: {str(x)[:300]}\n  after:  {str(y)[:300]}")
    works = [r["work"] for r in rb.values() if r.get("work") is not None]
    if works:
        print(f"declaration work of the laws (second dump): largest {max(works)}, median {int(np.median(works))}")
    print(f"{len(common)} laws in both dumps ({len(set(ra) ^ set(rb))} in one only): {same} compile to the same "
          f"values, degree and parameters (largest relative difference {worst:.1e}), {differ} differ; "
          f"{both_refused} refused by both, {refused_now} newly refused, {refused_before} refused before only")
    return 1 if differ or refused_now else 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dump", metavar="OUT.json")
    p.add_argument("--compare", nargs=2, metavar=("BEFORE.json", "AFTER.json"))
    args = p.parse_args(argv)
    if args.dump:
        dump(args.dump)
    if args.compare:
        return compare(*args.compare)
    return 0


if __name__ == "__main__":
    sys.exit(main())
