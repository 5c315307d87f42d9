"""Shared fixtures: paths to the repository, the shared real data, and seeded RNGs."""
from __future__ import annotations

import signal
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

#: Fixtures of the output tests (runner, setup, slow_setup, emg_example), usable by every test.
pytest_plugins = ["results_helpers"]

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()

#: failure deadline (s) for a child process or a condition a test waits for: generous, so that a
#: loaded machine (a shared 2-core box, a cold compile cache) is never mistaken for a hang; no
#: outcome depends on it (tests synchronise by readiness, never by elapsed time)
DEADLINE_S = 600


@contextmanager
def interactive_sigint():
    """Children started inside get SIGINT as in a terminal.

    A suite started as a background job of a non-interactive shell inherits SIGINT ignored, and
    passes it on ignored to the processes it starts (nmsctl then rightly keeps it so), which would
    make a SIGINT case test nothing. A Python handler set here becomes the default action in a
    child after exec.
    """
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def shared_path(*parts: str) -> Path:
    """Path inside ../shared/data; skips the calling test when it is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data not available: {path}")
    return path


@pytest.fixture
def rng():
    """A seeded generator so every randomised test is reproducible."""
    return np.random.default_rng(20261212)


@pytest.fixture
def shared_data():
    """The ../shared/data folder (test skipped when absent)."""
    return shared_path()


@pytest.fixture
def repo():
    return REPO
