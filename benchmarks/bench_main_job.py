"""The main job (`hbcore run`, the paper's default scenes): CPU and wall per scene, old and new, and their tables compared.

Each default scene runs as ``hbcore run SCENE --no-progress`` in a child process of its own, on the
tree here and (``--old REV``) on a ``git archive`` of an older revision; the child's CPU time (its
worker processes included: ``resource.getrusage(RUSAGE_CHILDREN)``), wall time and the load
average before and after are printed.  Each child pays the import (about 2.5 s CPU) that one
``hbcore run`` pays once.  On a shared machine the CPU time is the figure to compare; the wall
time depends on the cores the others leave (the maps' pool takes only the free ones).

With ``--old``, every CSV and scene JSON both revisions wrote is compared
(:mod:`compare_main_job`): text must be equal, numbers are reported by their largest absolute and
relative difference (work counters, timings and provenance left out).

    python benchmarks/bench_main_job.py                   # this tree
    python benchmarks/bench_main_job.py --old a623e29     # and the revision before issue 22's main-job work
    python benchmarks/bench_main_job.py --quiet-plan      # pools as on quiet cores: the quiet wall time estimated

``--quiet-plan`` (a shared machine cannot be made quiet): each child sees a load average of 0, so
every pool takes all the cores of the affinity as it would on an idle machine, and reports its own
CPU and its workers' apart; the quiet wall time is estimated as the sum over scenes of the own
CPU plus the workers' CPU over the cores, with the import paid once (:func:`quiet_estimate`).
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_main_job import compare  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = ("fig2", "fig3", "fig4", "fig5", "fig6", "claims", "energy")


def _load():
    with open("/proc/loadavg") as fh:
        return fh.read().split()[0]


#: ``--quiet-plan``: the child runs ``hbcore`` with a load average of 0, so that every pool (the
#: maps', the scenes') plans as on a quiet machine and takes every core of the affinity, and
#: reports its own CPU and its workers' apart
QUIET = r"""
import atexit, json, os, resource, sys
os.getloadavg = lambda: (0.0, 0.0, 0.0)
def _report():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    sys.stderr.write("\nCPU-SPLIT " + json.dumps([s.ru_utime + s.ru_stime, c.ru_utime + c.ru_stime]) + "\n")
atexit.register(_report)
import hbcore_cli
sys.argv = ["hbcore"] + sys.argv[1:]
hbcore_cli.main()
"""


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run_scenes(tree, out, scenes=SCENES, log=print, quiet_plan=False):
    """``{scene: (wall s, CPU s, 'load before->after', (own CPU s, workers' CPU s) or None)}`` of
    ``hbcore run SCENE`` on ``tree`` (``quiet_plan``: every pool planned as on a quiet machine)."""
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([tree, os.path.join(tree, "plugins", "coulomb_pwm"),
                                           os.path.join(tree, "plugins", "contact")]))
    res = {}
    for scene in scenes:
        r0, t0, l0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter(), _load()
        cmd = [sys.executable] + (["-c", QUIET] if quiet_plan else ["-m", "hbcore_cli"])
        args = ["run", scene, "--out", out, "--no-progress"] if scene else ["list"]  # "": the import alone
        p = subprocess.run(cmd + args, env=env, cwd=tree, capture_output=True, text=True)
        wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode:
            raise RuntimeError(f"hbcore run {scene} failed on {tree}:\n{p.stderr[-3000:]}")
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        split = None
        if quiet_plan:
            split = tuple(json.loads(p.stderr.rsplit("CPU-SPLIT ", 1)[1].split("\n", 1)[0]))
        res[scene] = (wall, cpu, f"{l0}->{_load()}", split)
        log(f"  {scene or 'import':8s} wall {wall:6.1f} s  CPU {cpu:6.1f} s  load {res[scene][2]}"
            + (f"  own {split[0]:.1f} s, workers {split[1]:.1f} s" if split else ""))
    return res


def quiet_estimate(res, log=print):
    """The main job's wall time on quiet cores, from a ``quiet_plan`` run: per scene its own CPU
    (the parent: serial) plus its workers' CPU over the cores (balanced: a lower bound; the
    tail of a batch adds up to one task), the import paid once (the ``import`` row: ``hbcore
    list``) instead of once a scene."""
    n = _cores()
    imp = res[""][1]
    scenes = [s for s in res if s]
    per = {s: res[s][3][0] + res[s][3][1] / n for s in scenes}
    total = sum(per.values()) - (len(scenes) - 1) * imp
    log("\nquiet estimate (own CPU + workers' CPU / %d cores), the import (%.1f s) once:" % (n, imp))
    for s in scenes:
        log(f"  {s:8s} {per[s]:6.1f} s")
    log(f"  total    {total:6.1f} s (all serial: {sum(res[s][1] for s in scenes) - (len(scenes) - 1) * imp:.1f} s CPU)")
    return total


def main(old=None, scenes=SCENES, quiet_plan=False):
    with tempfile.TemporaryDirectory(prefix="hbcore_mainjob_") as tmp:
        runs = {}
        if old:
            tree = os.path.join(tmp, "old")
            os.makedirs(tree)
            archive = subprocess.run(["git", "-C", ROOT, "archive", old], check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", tree], input=archive, check=True)
            print(f"{old} (git archive):")
            runs["old"] = run_scenes(tree, os.path.join(tmp, "out_old"), scenes, quiet_plan=quiet_plan)
        print("this tree:")
        runs["new"] = run_scenes(ROOT, os.path.join(tmp, "out_new"), scenes + (("",) if quiet_plan else ()),
                                 quiet_plan=quiet_plan)
        if quiet_plan:
            quiet_estimate(runs["new"])
            runs["new"].pop("")
        print("\n| scene | " + " | ".join(f"{k} CPU s | {k} wall s" for k in runs) + " |")
        for s in scenes:
            print(f"| {s} | " + " | ".join(f"{r[s][1]:.1f} | {r[s][0]:.1f}" for r in runs.values()) + " |")
        print("| total | " + " | ".join(f"{sum(v[1] for v in r.values()):.1f} | {sum(v[0] for v in r.values()):.1f}"
                                       for r in runs.values()) + " |")
        if old:
            print("\ntables and JSON, old vs new (benchmarks/compare_main_job.py):")
            compare(os.path.join(tmp, "out_old"), os.path.join(tmp, "out_new"))


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", help="also run this revision (git archive) and compare its tables")
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma list (default: the main job's)")
    parser.add_argument("--quiet-plan", action="store_true",
                        help="every pool planned as on a quiet machine (load 0: all cores), each scene's own and its "
                             "workers' CPU apart, and the quiet wall time estimated from them")
    args = parser.parse_args()
    main(args.old, tuple(s for s in args.scenes.split(",") if s), quiet_plan=args.quiet_plan)
