"""Where the embedded examples are, so printed templates point at files that exist.

The examples (``example_data/``, ``models/``) live in the source tree next to the ``nmsctl``
package (a checkout or an editable install). The printed run template names them relative to
the repository; :func:`localise_template` makes those paths absolute, so the template runs on
the example data whichever folder it is saved in.
"""
from __future__ import annotations

import re
from pathlib import Path

__all__ = ["source_root", "localise_template"]


def source_root() -> Path | None:
    """The repository holding ``example_data/`` and ``models/``, or None (a wheel install)."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "example_data").is_dir() and (root / "models").is_dir() else None


def localise_template(text: str) -> str:
    """Replace ``../example_data/...`` and ``../models/...`` by absolute paths when they exist,
    and the results directory by one relative to the saved template."""
    root = source_root()
    if root is None:
        return text

    def absolute(m):
        p = root / m.group(2)
        return f"{m.group(1)}{p}" if p.exists() else m.group(0)

    text = re.sub(r'([">])\.\./((?:example_data|models)/[^"<]+)', absolute, text)
    return text.replace("<resultsDirectory>../results/", "<resultsDirectory>results/")
