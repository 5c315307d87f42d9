"""The install and the kernel cache: nothing in the package, NUMBA_CACHE_DIR, the README's commands, a plain pip install."""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DEADLINE_S
from results_helpers import (
    REPO,
    nmsctl_cmd,
    subprocess_env,
)


def test_kernel_cache_is_outside_the_package():
    import nmsctl

    cache = Path(os.environ["NUMBA_CACHE_DIR"]).resolve()
    package = Path(nmsctl.__file__).resolve().parent
    assert package not in cache.parents and cache != package


@pytest.mark.slow
def test_numba_cache_dir_is_honoured_and_nothing_lands_in_the_package(tmp_path, setup):
    cache = tmp_path / "kernels"
    before = _package_cache_files()
    r = subprocess.run(nmsctl_cmd("-q", "run", setup), env=subprocess_env(NUMBA_CACHE_DIR=str(cache)),
                       capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    assert list(cache.rglob("*.nbi")), "compiled kernels were not cached where NUMBA_CACHE_DIR says"
    assert _package_cache_files() == before


def _package_cache_files() -> set[Path]:
    """Compiled-kernel files inside the installed package (nmsctl promises there are none new)."""
    import nmsctl

    return set(Path(nmsctl.__file__).resolve().parent.rglob("*.nb[ic]"))


def _compile_one_kernel(env, *, first: str = "", then: str = "") -> list[str]:
    """Compile one MTU kernel in a fresh interpreter with ``env``; the lines it printed: numba's
    cache folder, then whatever ``then`` prints (``first`` runs before nmsctl is imported)."""
    code = (first + "import numpy as np\n"
            "import nmsctl\n"
            "from numba.core import config\n"
            "from nmsctl.mtu.kernels import _stiff_x_kernel\n"
            "out = np.empty((1, 3))\n"
            "_stiff_x_kernel(np.ones((3, 1)), np.zeros(1), np.full(1, 0.5), np.ones(1), out)\n"
            "print(config.CACHE_DIR)\n" + then)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()


def test_kernel_cache_is_nmsctls_even_when_numba_was_imported_first(tmp_path):
    """A script that imports numba before nmsctl (as the benchmarks do) must not get numba's
    in-tree cache: there a kernel is re-validated only against its own file, so after an edit of
    a helper it inlines (curves.py) the stale kernel would be loaded."""
    before = _package_cache_files()
    env = subprocess_env(XDG_CACHE_HOME=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    used = Path(_compile_one_kernel(env, first="import numba\n")[0])
    assert tmp_path / "nmsctl" / "numba" in used.parents
    assert list(used.rglob("*.nbi")), "the kernel was not cached in nmsctl's per-sources folder"
    assert _package_cache_files() == before


@pytest.mark.slow
def test_an_unwritable_numba_cache_dir_is_replaced_and_said(tmp_path, setup):
    """numba falls back to caching inside the installed package when NUMBA_CACHE_DIR cannot be
    written; nmsctl caches in a temporary folder instead, and every command says so."""
    import nmsctl

    before = _package_cache_files()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = subprocess_env(NUMBA_CACHE_DIR=str(blocker / "cache"), TMPDIR=str(temp))
    used, reason = _compile_one_kernel(env, then="print(nmsctl.NUMBA_CACHE_REDIRECT[1])\n")
    assert Path(used).parent == temp / f"nmsctl-numba-{os.getuid()}" and reason == "Not a directory", (used, reason)
    assert Path(used).name == nmsctl._cache_stamp()  # one folder per state of the sources, as the per-user one
    assert list(Path(used).rglob("*.nbi")), "the kernel was not cached in the stand-in folder"
    assert _package_cache_files() == before
    r = subprocess.run(nmsctl_cmd("run", setup, "--check"), env=env, capture_output=True, text=True,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if "NUMBA_CACHE_DIR" in ln]
    assert len(said) == 1 and str(blocker / "cache") in said[0] and used in said[0], r.stderr
    assert sorted(p.name for p in tmp_path.iterdir() if p.name not in ("case",)) == ["file", "tmp"]


def _cache_state(env, before_import=""):
    """NUMBA_CACHE_DIR, numba's CACHE_DIR and nmsctl's redirect in a fresh interpreter (nothing compiled)."""
    code = (before_import + "import os, nmsctl\nfrom numba.core import config\n"
            "print(repr((os.environ['NUMBA_CACHE_DIR'], config.CACHE_DIR, nmsctl.NUMBA_CACHE_REDIRECT)))\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip())


def test_an_empty_numba_cache_dir_gets_nmsctls_folder(tmp_path):
    """numba takes NUMBA_CACHE_DIR="" for unset and caches inside the package; nmsctl must not."""
    env = subprocess_env(NUMBA_CACHE_DIR="", XDG_CACHE_HOME=str(tmp_path))
    for first in ("", "import numba\n"):
        environ, config, redirect = _cache_state(env, first)
        assert environ == config and tmp_path / "nmsctl" / "numba" in Path(config).parents, (first, config)
        assert redirect is None


def test_a_probe_of_the_same_pid_does_not_make_a_folder_unwritable(tmp_path):
    """Another host on a shared folder (or a killed process) can leave a probe named by this pid."""
    cache = tmp_path / "kernels"
    cache.mkdir()
    env = subprocess_env(NUMBA_CACHE_DIR=str(cache), TMPDIR=str(tmp_path))
    same_pid = f"open(os.path.join({str(cache)!r}, '.nmsctl-write-test-%d' % os.getpid()), 'w').close()\n"
    environ, config, redirect = _cache_state(env, "import os\n" + same_pid)
    assert redirect is None and environ == config == str(cache)


def test_an_unusable_stand_in_folder_is_not_used(tmp_path):
    """$TMPDIR/nmsctl-numba-UID taken by a file (or another user): a fresh private folder instead,
    never the package."""
    before = _package_cache_files()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    temp = tmp_path / "tmp"
    temp.mkdir()
    (temp / f"nmsctl-numba-{os.getuid()}").write_text("taken")
    env = subprocess_env(NUMBA_CACHE_DIR=str(blocker / "cache"), TMPDIR=str(temp))
    used = Path(_compile_one_kernel(env)[0])
    private = used.parent
    assert private.parent == temp and private.is_dir() and (private.stat().st_mode & 0o077) == 0, used
    assert list(used.rglob("*.nbi")), "the kernel was not cached in the stand-in folder"
    assert _package_cache_files() == before


@pytest.mark.slow
def test_an_unwritable_per_user_folder_is_replaced_and_said(tmp_path, setup):
    """NUMBA_CACHE_DIR unset and the per-user folder unwritable: the same stand-in and warning."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env = subprocess_env(XDG_CACHE_HOME=str(blocker), TMPDIR=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    environ, config, redirect = _cache_state(env)
    assert redirect is not None and Path(redirect[0]).parents[2] == blocker and redirect[1] == "Not a directory"
    assert environ == redirect[2] and Path(environ).parent == tmp_path / f"nmsctl-numba-{os.getuid()}"
    r = subprocess.run(nmsctl_cmd("run", setup, "--check"), env=env, capture_output=True, text=True,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if "cannot be written" in ln]
    assert len(said) == 1 and redirect[0] in said[0] and redirect[2] in said[0], r.stderr


def test_first_run_compilation_is_announced(tmp_path, monkeypatch):
    import nmsctl.mtu
    from nmsctl.cli import common

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert not common.kernels_cached()
    src = os.path.abspath(os.path.dirname(nmsctl.mtu.__file__))
    sub = tmp_path / f"mtu_{hashlib.sha1(src.encode()).hexdigest()}"
    sub.mkdir()
    (sub / "kernels._equilibrium_kernel-419.py311.nbi").write_bytes(b"")
    assert common.kernels_cached()


def test_ci_runs_the_readme_setup_commands_in_order():
    r = subprocess.run([sys.executable, str(REPO / ".ci" / "readme_commands.py"), str(REPO / "README.md")],
                       capture_output=True, text=True, check=True)
    commands = r.stdout.strip().splitlines()
    assert len(commands) == 2
    assert "nmsctl " in commands[0] and ("pip install . " in commands[0] or 'pip install ".[' in commands[0])
    assert "pytest" in commands[1] and 'pip install -e ".[test]"' in commands[1]
    ci = (REPO / ".ci" / "run").read_text()
    assert "readme_commands.py" in ci
    assert f"TEST_COMMAND='{commands[1]}'" in ci and "\npython -m pytest\n" in ci


def test_package_list_names_every_subpackage():
    """pyproject.toml lists the packages (two are mapped example folders): none may be forgotten."""
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "nmsctl").rglob("__init__.py")}
    assert found <= set(config["packages"])
    for package, folder in config["package-dir"].items():
        assert package in config["packages"] and (REPO / folder).is_dir()


@pytest.mark.slow
def test_printed_run_template_finds_the_example_after_a_plain_install(tmp_path):
    """``pip install .`` (not editable), then the printed template names installed files that exist."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    for name in ("nmsctl", "example_data", "models"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]"))
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-compile", "--target", str(site),
                        str(src)], capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr[-3000:]
    shutil.rmtree(src)  # nothing may point back at the source tree
    env = dict(os.environ, PYTHONPATH=str(site), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    home = tmp_path / "home"
    home.mkdir()

    def installed(*cmd):
        return subprocess.run(cmd, env=env, cwd=home, capture_output=True, text=True, timeout=DEADLINE_S)

    where = installed(sys.executable, "-c", "import nmsctl; print(nmsctl.__file__)").stdout.strip()
    assert Path(where).is_relative_to(site), where
    tpl = installed(*nmsctl_cmd("run", "--print-template"))
    assert tpl.returncode == 0, tpl.stderr
    assert f"<model>{site / 'nmsctl' / 'example_models' / 'gait2392_knee_ankle_r.xml'}</model>" in tpl.stdout
    assert f'file="{site / "nmsctl" / "example_data" / "walk36" / "emg.sto"}"' in tpl.stdout
    body = re.sub(r"<!--.*?-->", "", tpl.stdout, flags=re.S)
    assert "../" not in body.replace("<resultsDirectory>results/", "") and str(REPO) not in tpl.stdout
    (home / "my_run.xml").write_text(tpl.stdout)
    r = installed(*nmsctl_cmd("run", "my_run.xml", "--check"))
    assert r.returncode == 0, r.stderr
    assert "my_run.xml: OK (1 trials, 11 MTUs, DOFs knee_angle_r, ankle_angle_r)" in r.stderr

