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
"""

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


def run_scenes(tree, out, scenes=SCENES, log=print):
    """``{scene: (wall s, CPU s, 'load before->after')}`` of ``hbcore run SCENE`` on ``tree``."""
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([tree, os.path.join(tree, "plugins", "coulomb_pwm"),
                                           os.path.join(tree, "plugins", "contact")]))
    res = {}
    for scene in scenes:
        r0, t0, l0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter(), _load()
        p = subprocess.run([sys.executable, "-m", "hbcore_cli", "run", scene, "--out", out, "--no-progress"],
                           env=env, cwd=tree, capture_output=True, text=True)
        wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode:
            raise RuntimeError(f"hbcore run {scene} failed on {tree}:\n{p.stderr[-3000:]}")
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        res[scene] = (wall, cpu, f"{l0}->{_load()}")
        log(f"  {scene:8s} wall {wall:6.1f} s  CPU {cpu:6.1f} s  load {res[scene][2]}")
    return res


def main(old=None, scenes=SCENES):
    with tempfile.TemporaryDirectory(prefix="hbcore_mainjob_") as tmp:
        runs = {}
        if old:
            tree = os.path.join(tmp, "old")
            os.makedirs(tree)
            archive = subprocess.run(["git", "-C", ROOT, "archive", old], check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", tree], input=archive, check=True)
            print(f"{old} (git archive):")
            runs["old"] = run_scenes(tree, os.path.join(tmp, "out_old"), scenes)
        print("this tree:")
        runs["new"] = run_scenes(ROOT, os.path.join(tmp, "out_new"), scenes)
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
    args = parser.parse_args()
    main(args.old, tuple(s for s in args.scenes.split(",") if s))
