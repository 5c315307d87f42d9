"""Run ``nmsctl`` with one rename of the results commit held, as on a slow file system.

Test-only wrapper: ``python tests/slow_commit.py WHEN READY GO nmsctl-arguments...`` runs the
nmsctl command line in this process with :func:`os.replace` wrapped. When the commit's rename
WHEN has been done (``old``: the previous results moved aside, before the new ones are moved in;
``new``: the new results moved in, just after the swap), the wrapper writes the file READY and
waits until the file GO exists, then lets the command go on. A test signals or kills the
process between the two (synchronised by READY, whatever the machine's speed).

An idle thread is started first: it stands for the numba and BLAS worker threads of a real
run, which can take a process-directed signal that the main thread blocks.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path


def _hold(when: str, ready: Path, go: Path) -> None:
    real_replace = os.replace

    def replace(src, dst, *args, **kwargs):
        real_replace(src, dst, *args, **kwargs)
        moved_aside = ".nmsctl-old-" in Path(dst).name
        moved_in = ".nmsctl-stage-" in Path(src).name and ".nmsctl-" not in Path(dst).name
        if (when == "old" and moved_aside) or (when == "new" and moved_in):
            ready.write_text(f"{os.getpid()}\n")
            while not go.exists():  # the test sends its signal now
                time.sleep(0.01)

    os.replace = replace


def main() -> None:
    when, ready, go, *argv = sys.argv[1:]
    # SIGINT as in a terminal: a suite started as a background job inherits it ignored (and
    # nmsctl then rightly keeps it so), which would make the SIGINT cases test nothing
    signal.signal(signal.SIGINT, signal.default_int_handler)
    threading.Thread(target=threading.Event().wait, daemon=True).start()
    _hold(when, Path(ready), Path(go))
    from nmsctl.cli.main import cli

    cli.main(args=argv, prog_name="nmsctl")


if __name__ == "__main__":
    main()
