"""A run you can trust: a broken plugin is skipped, and the published files are verified.

1. A plugin whose hook answers junk (``{"junk": 42}`` for scenes) is registered next to the
   built-ins: it is skipped with a ``PluginWarning`` naming it, and everything else works.
2. The built-in ``duffing`` scene runs into ``out_dir``: its CSVs, PNG and JSON are published
   together with ``duffing.manifest.json`` (run id, parameters, sha256 of each file).
3. :func:`verify` re-reads the directory the way any consumer should: same run id in the JSON
   and the manifest, every hash matching.  Tampering with the CSV is detected.

Run: ``python examples/verified_run.py [--out-dir DIR] [--fast]``.
"""

import hashlib
import json
import os
import types
import warnings

import hbcore


def verify(out_dir, scene):
    """``(ok, problems)``: do the files of ``scene`` in ``out_dir`` come from one run, unaltered?"""
    manifest = json.load(open(os.path.join(out_dir, f"{scene}.manifest.json")))
    meta = json.load(open(os.path.join(out_dir, f"{scene}.json")))
    problems = [] if meta.get("run_id") == manifest["run_id"] else ["run id of the JSON differs"]
    for entry in manifest["files"]:
        with open(os.path.join(out_dir, entry["name"]), "rb") as fh:
            if hashlib.sha256(fh.read()).hexdigest() != entry["sha256"]:
                problems.append(f"{entry['name']} does not match the manifest")
    return not problems, problems


def main(out_dir="verified-run", fast=False):
    junk = types.ModuleType("junk_plugin")

    @hbcore.hookimpl
    def hbcore_register_scenes():
        return {"junk": 42}

    junk.hbcore_register_scenes = hbcore_register_scenes
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pm = hbcore.make_plugin_manager(load_entrypoints=False, plugins=[junk])
    skipped = [str(w.message) for w in caught if issubclass(w.category, hbcore.PluginWarning)]

    scene = hbcore.get_registry("scenes", pm)["duffing"]()
    overrides = {"n_omega": "11" if fast else "41", "n_harmonics": "3"}
    result = scene.run(out_dir, overrides, progress=False)
    ok, problems = verify(out_dir, "duffing")

    # a consumer notices an altered file
    csv_path = os.path.join(out_dir, "duffing.csv")
    original = open(csv_path, "rb").read()
    with open(csv_path, "ab") as fh:
        fh.write(b"# edited by hand\n")
    tampered_ok, tampered_problems = verify(out_dir, "duffing")
    with open(csv_path, "wb") as fh:
        fh.write(original)

    for line in skipped:
        print("skipped:", line)
    print(f"published {', '.join(os.path.basename(f) for f in result.files)} (run {result.run_id[:12]})")
    print("verified:", ok, problems, "| after editing the CSV:", tampered_ok, tampered_problems)
    return {"skipped": skipped, "files": [os.path.basename(f) for f in result.files], "run_id": result.run_id,
            "verified": ok, "tampered_detected": not tampered_ok, "tampered_problems": tampered_problems}


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=os.path.join(os.path.dirname(__file__), "output", "verified_run"))
    ap.add_argument("--fast", action="store_true")
    a = ap.parse_args()
    main(a.out_dir, a.fast)
