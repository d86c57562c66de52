"""Layer: application.  Command line: ``hbcore run [SCENE] [--set name=value ...] [--out DIR]``, ``hbcore list``, ``hbcore plugins``.

Bare ``hbcore`` prints this help and exits 0; ``hbcore run SCENE --help`` lists the scene's
parameters.  ``hbcore run`` without a scene runs every scene marked ``default_run`` (with the reference
plugin installed: the paper reproduction, all figures and the claims table) into
``./hbcore-results/``.  Scenes come from the plugin registry (``hbcore_register_scenes``).

Exit status (``docs/outputs.md``, "Exit codes"): 0 done; 3 done, but some solved points did not
converge (the files are published, those rows have ``converged=False``; the last line on stderr
names the scenes); 2 refused input (unknown scene or parameter, a value out of range, an
unusable or busy ``--out``, an unknown plugin name), with a one-line message and no traceback;
4 the results could not be written (disk full, an I/O error: nothing of that scene published,
earlier files intact), one line; 130 after SIGINT, 143 after SIGTERM.  ``--plugin NAME``
(repeatable, before or after the command) prefers that plugin's registrations where two plugins
register one name (``HBCORE_PREFER_PLUGINS``, ``docs/plugins.md``).  ``--out`` is checked and locked before any work, and each
scene's files are published together with a manifest (see :mod:`hbcore.scenes`), so a refused,
failed or interrupted run publishes nothing partial.  On SIGINT/SIGTERM the worker processes
of this run (process pools of :func:`hbcore.response_map` and of the scenes) are terminated at
once (killed if still alive after 1 s), pending work is dropped, and the command exits.
"""

import argparse
import logging
import multiprocessing
import os
import signal
import sys
import time
import warnings

from . import plugins, scenes as _scenes_mod
from .errors import HBError, PublishError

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
        try:  # registration checked the metadata; a class whose attributes raise is still said, not fatal
            mark = "*" if getattr(cls, "default_run", False) else " "
            lines = [f"{mark} {name:10s} {cls.title}  [{origins[name]}]\n"]
            if args.verbose:
                lines += [f"      {pname:16s} {spec.describe()}\n" for pname, spec in cls.parameters.items()]
        except Exception as exc:  # noqa: BLE001 - a plugin's metadata, whatever is wrong with it
            lines = [f"? {name:10s} (its metadata cannot be read: {type(exc).__name__}: {exc})  [{origins[name]}]\n"]
        out.write("".join(lines))
    out.write("(* = part of `hbcore run` without a scene; `hbcore list -v` shows parameters)\n")
    return 0


def cmd_plugins(args, out):
    for info in plugins.plugin_info():
        out.write(f"{info['name']}  ({info['distribution']} {info['version']})\n")
        for kind, names in sorted(info["provides"].items()):
            out.write(f"    {kind:9s} {', '.join(names)}\n")
    failures = plugins.plugin_failures()
    for title, group in (("skipped plugins", [f for f in failures if f.item is None]),
                         ("dropped registrations", [f for f in failures if f.item is not None])):
        if group:
            out.write(f"{title} ({len(group)}):\n")
        for f in group:
            where = f"entry point {f.entry_point!r}" if f.entry_point else "no entry point"
            what = f" {f.item}" if f.item else ""
            out.write(f"  {f.plugin}{what}  ({where}) [{f.stage}]: {f.reason}\n")
    return 0


def scene_help(name, cls):
    """Text of ``hbcore run SCENE --help``: the scene's title and every parameter with its default."""
    lines = [f"usage: hbcore run {name} [--set NAME=VALUE ...] [--out DIR] [--no-progress]", "",
             f"{name}: {cls.title}", "", "parameters (--set NAME=VALUE; kind=default [allowed]  meaning):"]
    lines += [f"  {pname:16s} {spec.describe()}" for pname, spec in cls.parameters.items()] or ["  (none)"]
    return "\n".join(lines) + "\n"


def cmd_run(args, out):
    scenes = _scenes()
    if args.help:
        if args.scene is None:
            args.run_parser.print_help(out)
        elif args.scene not in scenes:
            raise ValueError(f"unknown scene {args.scene!r}; valid scenes: {sorted(scenes)}.")
        else:
            out.write(scene_help(args.scene, scenes[args.scene]))
        return 0
    overrides = _parse_sets(args.set)
    # off a terminal (a log file, CI): one line per sub-task instead of a redrawn bar
    progress = False if args.no_progress else (True if sys.stderr.isatty() else "log")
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
    failed = []
    with _scenes_mod.output_lock(args.out, "--out") as out_path:  # checked and locked before any work
        for sc in instances:
            res = sc.run(out_path, overrides if args.scene else None, progress=progress)
            args.published.append(sc.name)
            out.write(f"{sc.name}: {res.elapsed:.1f} s -> {', '.join(os.path.basename(f) for f in res.files)}\n")
            counts = res.metadata.get("unconverged_points") or {}
            if counts.get("failed"):
                failed.append(f"{sc.name}: {counts['failed']} of {counts['total']} points did not converge")
    out.write(f"total {time.perf_counter() - t0:.1f} s, results in {out_path}\n")
    if failed:  # said at the end, where it is seen; the files are published (NaN rows flagged)
        sys.stderr.write("hbcore: " + "; ".join(failed) + " (rows with converged=False; see each scene's JSON)\n")
        return 3
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="hbcore", description="harmonic balance studies (scenes) from hbcore plugins")
    common = argparse.ArgumentParser(add_help=False)
    plugin_help = ("prefer this plugin (entry-point or distribution name) where two plugins register one "
                   "name (repeatable; HBCORE_PREFER_PLUGINS)")
    p.add_argument("--plugin", action="append", default=[], metavar="NAME", help=plugin_help)
    common.add_argument("--plugin", action="append", default=argparse.SUPPRESS, metavar="NAME", help=plugin_help)
    sub = p.add_subparsers(dest="command")
    # -h is ours: `hbcore run SCENE --help` lists that scene's parameters (argparse's would not)
    r = sub.add_parser("run", parents=[common], add_help=False,
                       help="run a scene (default: every default-run scene, e.g. the paper reproduction)")
    r.add_argument("-h", "--help", action="store_true", help="show this help (with a scene: its parameters) and exit")
    r.add_argument("scene", nargs="?", help="scene name (see `hbcore list`)")
    r.add_argument("--set", action="append", metavar="NAME=VALUE", help="set a scene parameter (repeatable)")
    r.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default ./{DEFAULT_OUT})")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    l = sub.add_parser("list", parents=[common], help="list the scenes")
    l.add_argument("-v", "--verbose", action="store_true", help="also list parameters")
    sub.add_parser("plugins", parents=[common], help="list loaded plugins with versions and what they register")
    p._run_parser = r
    return p


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM received by the ``hbcore`` command (a KeyboardInterrupt: cleanups run)."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop_workers(timeout=1.0):
    """Terminate this process's multiprocessing children (pool workers), kill the stubborn ones."""
    children = multiprocessing.active_children()
    for p in children:
        p.terminate()
    deadline = time.monotonic() + timeout
    for p in children:
        p.join(max(deadline - time.monotonic(), 0.0))
    for p in children:
        if p.is_alive():
            p.kill()
            p.join(0.5)
    return len(children)


class _SignalGuard:
    """SIGINT/SIGTERM -> stop the workers, then raise :class:`Interrupted` in the main thread."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.pid = os.getpid()
        self.received = None
        self._old = {}

    def _handler(self, signum, frame):
        if os.getpid() != self.pid:
            # A forked worker inherited this handler: behave as the default action (die).
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if self.received is not None:  # already cancelling: let the cleanup finish
            return
        self.received = signum
        _stop_workers()
        raise Interrupted(signum)

    def __enter__(self):
        if threading_main():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def threading_main():
    import threading

    return threading.current_thread() is threading.main_thread()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(f"hbcore: warning: {message}\n")


def main(argv=None):
    """Entry point of the ``hbcore`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if os.environ.get("HBCORE_TRACE_PLUGINS", "").strip() not in ("", "0"):
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    if args.command is None:  # bare `hbcore`: say what it does rather than start hours of work
        parser.print_help(sys.stdout)
        return 0
    args.run_parser = parser._run_parser
    args.published = []
    if args.plugin:  # for this command and its worker processes (the manager is built later)
        earlier = os.environ.get("HBCORE_PREFER_PLUGINS", "").strip()
        os.environ["HBCORE_PREFER_PLUGINS"] = ",".join(args.plugin + ([earlier] if earlier else []))
    handlers = {"run": cmd_run, "list": cmd_list, "plugins": cmd_plugins}
    with warnings.catch_warnings(), _SignalGuard():
        warnings.showwarning = _show_warning
        try:
            return handlers[args.command](args, sys.stdout)
        except BrokenPipeError:  # `hbcore list | head`: the reader left; say nothing more
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 128 + int(signal.SIGPIPE)
        except PublishError as exc:
            sys.stderr.write(f"hbcore: error: {exc}\n")
            return 4
        except OSError as exc:  # writing outside a scene's publication (the lock, the folder): still one line
            where = f" ({exc.filename})" if exc.filename else ""
            sys.stderr.write(f"hbcore: error: {exc.strerror or exc}{where}; nothing partial was published.\n")
            return 4
        except (ValueError, TypeError, HBError) as exc:
            sys.stderr.write(f"hbcore: error: {exc}\n")
            return 2
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", signal.SIGINT)
            _stop_workers()
            done = f"; scenes finished before it stay published: {', '.join(args.published)}" if args.published else ""
            sys.stderr.write(f"hbcore: interrupted by {signal.Signals(signum).name}: the scene in progress "
                             f"published nothing{done}\n")
            return 128 + int(signum)


if __name__ == "__main__":
    sys.exit(main())
