"""Throwaway plugin distributions for fault-injection tests (no pip: a ``*.dist-info`` on sys.path).

``fake_distribution(root, "broken-plugin", {"broken": "broken_mod"}, {"broken_mod": SOURCE})``
writes ``root/broken_mod.py`` and ``root/broken_plugin-0.1.dist-info/{METADATA,entry_points.txt}``;
with ``root`` on ``sys.path`` (or ``PYTHONPATH`` of a subprocess) ``importlib.metadata`` finds
the entry points exactly as it finds an installed distribution's.
"""

import importlib
import os
import pathlib
import sys
import textwrap

ROOT = pathlib.Path(__file__).resolve().parents[1]


def fake_distribution(root, dist_name, entry_points, modules, version="0.1"):
    root = pathlib.Path(root)
    root.mkdir(parents=True, exist_ok=True)
    for modname, source in modules.items():
        (root / f"{modname}.py").write_text(textwrap.dedent(source))
    info = root / f"{dist_name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist_name}\nVersion: {version}\n")
    lines = "".join(f"{name} = {value}\n" for name, value in entry_points.items())
    (info / "entry_points.txt").write_text(f"[hbcore]\n{lines}")
    importlib.invalidate_caches()
    return root


def subprocess_env(*extra_paths, **env):
    """Environment for ``python -m hbcore.cli`` in a subprocess: this checkout first on the path."""
    out = dict(os.environ)
    paths = [str(p) for p in extra_paths] + [str(ROOT), str(ROOT / "plugins" / "coulomb_pwm")]
    out["PYTHONPATH"] = os.pathsep.join(paths + [p for p in [os.environ.get("PYTHONPATH")] if p])
    out["MPLBACKEND"] = "Agg"
    out.update(env)
    return out


PYTHON = sys.executable

#: A healthy plugin module: one scene ``tiny`` whose table ``tiny.csv`` is ``a\n1\n``.
TINY_SCENE_PLUGIN = """
import hbcore

class Tiny(hbcore.Scene):
    name = "tiny"
    title = "a scene of a healthy plugin"
    parameters = {}

    def compute(self, params, *, progress=None):
        return hbcore.SceneOutput(tables={"tiny": [{"a": 1}]})

@hbcore.hookimpl
def hbcore_register_scenes():
    return {"tiny": Tiny}
"""
