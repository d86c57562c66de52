import os

# Tests build their own plugin managers; never pick up whatever happens to be installed.
os.environ.setdefault("HBCORE_LOAD_PLUGINS", "0")
