"""Layer: foundation.  Old module paths of this release: ``hbcore.sweep`` is ``hbcore.analysis.sweep``, and so on.

A meta-path finder answers an import of a moved module with the module at its new place (the
same object, so ``monkeypatch.setattr(hbcore.sweep, ...)`` patches the code that runs).  Files at
the old paths would do the same, but a file left behind hides the move from git's rename
detection, and every edit made elsewhere to the old file would then conflict instead of following
the code to its new place.
"""

import importlib
import importlib.abc
import importlib.util
import sys

#: old dotted name -> new dotted name.
MOVED = {
    "hbcore.sweep": "hbcore.analysis.sweep",
    "hbcore.steady": "hbcore.analysis.steady",
    "hbcore.branches": "hbcore.analysis.branches",
    "hbcore.accuracy": "hbcore.analysis.accuracy",
    "hbcore.maps": "hbcore.analysis.maps",
    "hbcore.limitcycle": "hbcore.analysis.limitcycle",
    "hbcore.torus": "hbcore.analysis.torus",
    "hbcore.analysis.march": "hbcore.continuation.march",
    "hbcore.residual": "hbcore.orbit.harmonic",
    "hbcore.condensation": "hbcore.orbit.condensed",
    "hbcore.constraints": "hbcore.orbit.constraints",
    "hbcore.family": "hbcore.orbit.family",
    "hbcore.hybrid": "hbcore.orbit.hybrid",
    "hbcore.stability_method": "hbcore.stability.method",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def __init__(self):
        self._specs = {}

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        module = importlib.import_module(MOVED[spec.name])
        self._specs[module.__name__] = module.__spec__
        return module

    def exec_module(self, module):
        # The module at its new place has run already; only its own spec, which the import
        # machinery replaced by the alias's, is put back (reload, pickle and tools read it).
        module.__spec__ = self._specs.get(module.__name__, module.__spec__)


def install():
    """Put the finder on ``sys.meta_path`` once (idempotent)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())


def bind():
    """Import every old path once, so ``hbcore.sweep`` etc. are attributes of the package too."""
    for old in MOVED:
        importlib.import_module(old)
