"""A throw-away one-node SLURM cluster on localhost for the ``nmsctl slurm`` test.

Starts munged (own key, socket and files), slurmctld and slurmd (Debian's ``slurm-wlm``) with a
configuration in a temporary folder, waits until the node is idle (bounded), and stops all three
(by their own process ids) on exit. Needs root (slurmd runs tasks as the submitting user) and
the binaries; otherwise :func:`unavailable` says why, for a skip.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

BINARIES = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scontrol")
SBIN = ("/usr/sbin", "/usr/bin", "/sbin")


def _which(name):
    return shutil.which(name) or next((f"{d}/{name}" for d in SBIN if Path(f"{d}/{name}").is_file()), None)


def unavailable() -> str | None:
    """Why a local cluster cannot start here, or None."""
    missing = [b for b in BINARIES if _which(b) is None]
    if missing:
        return (f"SLURM/munge not installed ({', '.join(missing)} missing; Debian packages slurm-wlm and munge, "
                "see .ci/install-system-packages.sh)")
    if os.geteuid() != 0:
        return "a local slurmd must run as root to start tasks; not root here"
    return None


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CONF = """ClusterName=nmsctltest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={d_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={munge_socket}
CredType=cred/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/slurmctld.log
SlurmdLogFile={d}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
SchedulerType=sched/builtin
KillWait=5
OverTimeLimit=0
MinJobAge=600
InactiveLimit=0
MessageTimeout=20
SlurmctldTimeout=30
SlurmdTimeout=60
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem} State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""


@contextlib.contextmanager
def local_cluster(tmp: Path, timeout: float = 600.0):
    """Yield an environment dict (SLURM_CONF set) for sbatch/squeue/scontrol against the cluster."""
    d = Path(tmp)
    for sub in ("state", "spool", "munge"):
        (d / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(d / "munge", 0o700)
    key = d / "munge" / "munge.key"
    key.write_bytes(os.urandom(128))
    os.chmod(key, 0o400)
    sock = d / "munge" / "munge.socket"
    host = socket.gethostname().split(".")[0]
    mem = max(512, int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20 * 0.5))
    conf = d / "slurm.conf"
    conf.write_text(CONF.format(host=host, ctld_port=_free_port(), d_port=_free_port(), munge_socket=sock, d=d,
                                cpus=os.cpu_count() or 1, mem=mem))
    (d / "cgroup.conf").write_text("CgroupPlugin=autodetect\n")
    env = {**os.environ, "SLURM_CONF": str(conf)}
    procs = []
    try:
        procs.append(subprocess.Popen(
            [_which("munged"), "--foreground", "--force", f"--socket={sock}", f"--key-file={key}",
             f"--pid-file={d / 'munge' / 'munged.pid'}", f"--log-file={d / 'munge' / 'munged.log'}",
             f"--seed-file={d / 'munge' / 'munged.seed'}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait(lambda: sock.exists(), timeout, "munged did not create its socket", d / "munge" / "munged.log")
        procs.append(subprocess.Popen([_which("slurmctld"), "-D", "-i", "-f", str(conf)], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        def controller_up():
            if procs[-1].poll() is not None:
                raise RuntimeError(f"slurmctld exited ({procs[-1].returncode}):\n" + _tail(d / "slurmctld.log"))
            r = subprocess.run([_which("scontrol"), "ping"], env=env, capture_output=True, text=True)
            return r.returncode == 0 and "UP" in r.stdout

        # slurmd registers with a running controller: wait for it (readiness), not a fixed delay
        _wait(controller_up, timeout, "slurmctld did not answer", d / "slurmctld.log")
        procs.append(subprocess.Popen([_which("slurmd"), "-D", "-f", str(conf), "-N", host], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

        def idle():
            for p in procs:
                if p.poll() is not None:
                    raise RuntimeError(f"{p.args[0]} exited ({p.returncode}); see the logs in {d}:\n"
                                       + _tail(d / "slurmctld.log") + _tail(d / "slurmd.log"))
            r = subprocess.run([_which("scontrol"), "show", "node", host], env=env, capture_output=True, text=True)
            return r.returncode == 0 and "State=IDLE" in r.stdout

        _wait(idle, timeout, "the node did not become idle", d / "slurmd.log")
        yield env
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _tail(path, n=15):
    try:
        return "\n".join(Path(path).read_text().splitlines()[-n:]) + "\n"
    except OSError:
        return ""


def _wait(cond, timeout, what, log=None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        time.sleep(0.5)
    raise RuntimeError(f"{what} within {timeout:.0f} s" + (f"; last lines of {log}:\n{_tail(log)}" if log else ""))


def sbin(name):
    return _which(name)
