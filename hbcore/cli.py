"""Command line: ``hbcore run [SCENE] [--set name=value ...] [--out DIR]``, ``hbcore list``, ``hbcore plugins``.

``hbcore run`` without a scene runs every scene marked ``default_run`` (with the reference
plugin installed: the paper reproduction, all figures and the claims table) into
``./hbcore-results/``.  Scenes come from the plugin registry (``hbcore_register_scenes``).
"""

import argparse
import logging
import os
import sys
import time

from . import plugins

logger = logging.getLogger(__name__)

DEFAULT_OUT = "hbcore-results"


def _parse_sets(items):
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"`--set` expects name=value, got {item!r}.")
        key, value = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"`--set` expects name=value, got {item!r}.")
        out[key] = value.strip()
    return out


def _scenes():
    return plugins.get_registry("scenes")


def cmd_list(args, out):
    scenes = _scenes()
    origins = plugins.registry_origins("scenes")
    for name, cls in scenes.items():
        mark = "*" if getattr(cls, "default_run", False) else " "
        out.write(f"{mark} {name:10s} {cls.title}  [{origins[name]}]\n")
        if args.verbose:
            for pname, spec in cls.parameters.items():
                out.write(f"      {pname:16s} {spec.describe()}\n")
    out.write("(* = part of `hbcore run` without a scene; `hbcore list -v` shows parameters)\n")
    return 0


def cmd_plugins(args, out):
    for info in plugins.plugin_info():
        out.write(f"{info['name']}  ({info['distribution']} {info['version']})\n")
        for kind, names in sorted(info["provides"].items()):
            out.write(f"    {kind:9s} {', '.join(names)}\n")
    return 0


def cmd_run(args, out):
    scenes = _scenes()
    overrides = _parse_sets(args.set)
    progress = False if args.no_progress else None
    if args.scene is None:
        names = [n for n, c in scenes.items() if getattr(c, "default_run", False)]
        if not names:
            raise ValueError(f"no scene is marked for the default run; name one of {sorted(scenes)}.")
        if overrides:
            raise ValueError("`--set` needs a scene name (parameters differ between scenes).")
    else:
        if args.scene not in scenes:
            raise ValueError(f"unknown scene {args.scene!r}; valid scenes: {sorted(scenes)}.")
        names = [args.scene]
    instances = [scenes[n]() for n in names]
    for sc in instances:  # validate everything before computing anything
        sc.resolve(overrides if args.scene else None)
    t0 = time.perf_counter()
    for sc in instances:
        res = sc.run(args.out, overrides if args.scene else None, progress=progress)
        out.write(f"{sc.name}: {res.elapsed:.1f} s -> {', '.join(os.path.basename(f) for f in res.files)}\n")
    out.write(f"total {time.perf_counter() - t0:.1f} s, results in {os.path.abspath(args.out)}\n")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="hbcore", description="harmonic balance studies (scenes) from hbcore plugins")
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser("run", help="run a scene (default: every default-run scene, e.g. the paper reproduction)")
    r.add_argument("scene", nargs="?", help="scene name (see `hbcore list`)")
    r.add_argument("--set", action="append", metavar="NAME=VALUE", help="set a scene parameter (repeatable)")
    r.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default ./{DEFAULT_OUT})")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    l = sub.add_parser("list", help="list the scenes")
    l.add_argument("-v", "--verbose", action="store_true", help="also list parameters")
    sub.add_parser("plugins", help="list loaded plugins with versions and what they register")
    return p


def main(argv=None):
    """Entry point of the ``hbcore`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if os.environ.get("HBCORE_TRACE_PLUGINS", "").strip() not in ("", "0"):
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    if args.command is None:
        args = parser.parse_args(["run"] + list(argv if argv is not None else sys.argv[1:]))
    handlers = {"run": cmd_run, "list": cmd_list, "plugins": cmd_plugins}
    try:
        return handlers[args.command](args, sys.stdout)
    except (ValueError, TypeError) as exc:
        sys.stderr.write(f"hbcore: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("hbcore: interrupted (no partial result files are left)\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
