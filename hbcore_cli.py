"""The ``hbcore`` console command: the library is imported under a SIGINT guard, then run.

Importing hbcore (numpy, scipy, sympy, the plugins) takes seconds; a Ctrl-C in that time would
otherwise print a traceback from inside the import machinery.  Here it ends the command as an
interrupt during a run does: one line on stderr and exit code 130.  The command itself is
:func:`hbcore.cli.main`.
"""

import sys

__all__ = ["main"]


def main(argv=None):
    """Run :func:`hbcore.cli.main` with ``argv``; 130 when interrupted while importing it."""
    try:
        from hbcore.cli import main as run
    except KeyboardInterrupt:
        sys.stderr.write("hbcore: interrupted by SIGINT while starting: nothing was run or published\n")
        return 130
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
