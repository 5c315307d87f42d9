"""openhdemg 0.1.2's own analysis functions, loaded without its GUI and machine-learning dependencies.

CI installs openhdemg with ``--no-deps``. ``openhdemg.library.analysis`` imports
``openhdemg.library.tools``, which imports ``sklearn.svm.SVR`` (used only by ``compute_svr``,
which we do not call), and the package ``__init__`` imports the GUI (tkinter) and seaborn. We
load the three modules we call (``mathtools``, ``tools``, ``analysis``) from their files under
an empty package object, with a placeholder ``sklearn.svm`` module whose ``SVR`` raises if used,
so the functions run exactly as shipped.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
import types
from pathlib import Path

import pytest


def _placeholder_svr(*args, **kwargs):
    raise RuntimeError("sklearn is not installed; openhdemg's compute_svr is not available here")


def load_openhdemg():
    """(analysis, tools, mathtools) modules of the installed openhdemg, or skip."""
    spec = importlib.util.find_spec("openhdemg")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("openhdemg (test extra) is not installed: pip install --no-deps openhdemg==0.1.2")
    pytest.importorskip("matplotlib")
    root = Path(list(spec.submodule_search_locations)[0])
    saved = {k: sys.modules.get(k) for k in ("sklearn", "sklearn.svm", "openhdemg", "openhdemg.library")}
    try:
        if importlib.util.find_spec("sklearn") is None:
            sk, svm = types.ModuleType("sklearn"), types.ModuleType("sklearn.svm")
            svm.SVR = _placeholder_svr
            sk.svm = svm
            sys.modules["sklearn"], sys.modules["sklearn.svm"] = sk, svm
        pkg = types.ModuleType("openhdemg")
        pkg.__path__ = [str(root)]
        pkg.__spec__ = spec  # find_spec("openhdemg") keeps working for other tests
        lib = types.ModuleType("openhdemg.library")
        lib.__path__ = [str(root / "library")]
        lib.__spec__ = importlib.machinery.ModuleSpec("openhdemg.library", None, is_package=True)
        lib.__spec__.submodule_search_locations = lib.__path__
        sys.modules["openhdemg"], sys.modules["openhdemg.library"] = pkg, lib
        mods = []
        for name in ("mathtools", "tools", "analysis"):
            full = f"openhdemg.library.{name}"
            if full not in sys.modules:
                s = importlib.util.spec_from_file_location(full, root / "library" / f"{name}.py")
                m = importlib.util.module_from_spec(s)
                sys.modules[full] = m
                s.loader.exec_module(m)
            mods.append(sys.modules[full])
    finally:
        for k, v in saved.items():
            if k in ("openhdemg", "openhdemg.library"):
                continue  # the submodules keep their parent package objects
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    mathtools, tools, analysis = mods
    return analysis, tools, mathtools
