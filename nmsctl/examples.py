"""Where the embedded examples are, so printed templates point at files that exist.

The examples (``example_data/``, ``models/``) live in the source tree next to the ``nmsctl``
package (a checkout or an editable install). What the run template names (``walk36`` and the
gait2392 model) is also installed with the package, as ``nmsctl/example_data/`` and
``nmsctl/example_models/`` (``pyproject.toml`` maps the two folders), so a plain
``pip install .`` has it too. The printed run template names them relative to the repository;
:func:`localise_template` makes those paths absolute, so the template runs on the example data
whichever folder it is saved in.
"""
from __future__ import annotations

import re
from importlib.resources import files
from pathlib import Path

__all__ = ["source_root", "example_file", "localise_template"]

#: repository folder -> the package folder it is installed as
_INSTALLED_AS = {"example_data": "example_data", "models": "example_models"}


def source_root() -> Path | None:
    """The repository holding ``example_data/`` and ``models/``, or None (a wheel install)."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "example_data").is_dir() and (root / "models").is_dir() else None


def example_file(relative: str) -> Path | None:
    """An example file named relative to the repository (``models/x.xml``), or None when absent.

    The checkout's copy when there is one, else the copy installed with the package.
    """
    root = source_root()
    if root is not None:
        p = root / relative
        return p if p.exists() else None
    top, _, rest = relative.partition("/")
    if top not in _INSTALLED_AS or not rest:
        return None
    p = files("nmsctl").joinpath(_INSTALLED_AS[top], *rest.split("/"))
    return p if isinstance(p, Path) and p.exists() else None  # a real path (not inside a zip archive)


def localise_template(text: str) -> str:
    """Replace ``../example_data/...`` and ``../models/...`` by absolute paths when they exist,
    and the results directory by one relative to the saved template.
    """
    def absolute(m):
        p = example_file(m.group(2))
        return f"{m.group(1)}{p}" if p is not None else m.group(0)

    text = re.sub(r'([">])\.\./((?:example_data|models)/[^"<]+)', absolute, text)
    return text.replace("<resultsDirectory>../results/", "<resultsDirectory>results/")
