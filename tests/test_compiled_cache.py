"""The compiled kernels' on-disk cache (dough_cli/compiled.py): an index that other code wrote,
one whose signatures name a class this checkout lacks, is read as empty, never a failure."""

from __future__ import annotations

import importlib
import pickle
import sys
import textwrap

KERNEL = '''
from dough_cli.compiled import jit


@jit
def twice(x):
    return 2.0 * x
'''


def test_an_index_naming_a_missing_class_is_compiled_over(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "cached_kernel.py").write_text(textwrap.dedent(KERNEL))
    module = importlib.import_module("cached_kernel")
    assert module.twice(1.5) == 3.0  # compiled, and its index written
    index = module.twice._cache._cache_file
    # What another checkout's kernel leaves: signatures that name a class of a module not here.
    (tmp_path / "elsewhere.py").write_text("class Form:\n    pass\n")
    elsewhere = importlib.import_module("elsewhere")
    with open(index._index_path, "rb") as f:
        version = pickle.load(f)
    payload = pickle.dumps((index._source_stamp, {elsewhere.Form(): "x"}))
    with open(index._index_path, "wb") as f:
        pickle.dump(version, f)
        f.write(payload)
    del sys.modules["elsewhere"]
    (tmp_path / "elsewhere.py").unlink()
    del sys.modules["cached_kernel"]
    fresh = importlib.import_module("cached_kernel")  # a new process's view of the same cache
    assert fresh.twice(2.0) == 4.0
    assert fresh.twice._cache._cache_file._index_path == index._index_path
    with open(index._index_path, "rb") as f:  # its own index written over the foreign one
        pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    assert overloads and all(type(key).__module__ != "elsewhere" for key in overloads)
