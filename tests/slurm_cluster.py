"""A throw-away one-node SLURM cluster for testing the workflow's cluster path.

Everything lives in a
scratch folder: the cluster's own munge socket, ``slurm.conf``, free TCP ports,
state, spool, pid and log files.  The one file outside it is
``/etc/slurm/slurm.conf``, a symlink to the scratch config, needed because the
jobstep plugin strips ``SLURM_CONF`` before its nested ``srun``; it is created
only where no SLURM configuration exists (so a real site installation, or a
second test cluster started concurrently, is never touched: that run skips)
and removed at teardown.  A cluster orphaned by a test run killed without
teardown (its ``owner.pid`` process gone) is stopped by the next start.  ``stop()`` cancels every job of this cluster, stops
exactly the three daemons it started (by their pid files) and kills any process
still carrying this cluster's ``SLURM_CONF`` or unique ``SLURM_CLUSTER_NAME``
in its environment.

Usage::

    with SlurmCluster.started() as cluster:        # ClusterUnavailable if it cannot
        cluster.run(["sbatch", "--wrap", "true"])
        env = cluster.env                          # for snakemake subprocesses

``ensure_packages()`` installs slurm-wlm/munge (apt) and the Snakemake
executor plugin (pip) when missing; either raises ``ClusterUnavailable`` with
the reason, which the pytest fixture turns into a skip.
"""
from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from installs import apt_install, pip_install, run_captured

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "sinfo", "scancel", "scontrol", "srun")
PLUGIN_MODULE = "snakemake_executor_plugin_slurm"
PLUGIN_PACKAGE = "snakemake-executor-plugin-slurm"
PARTITION = "main"
ETC_CONF = Path("/etc/slurm/slurm.conf")

SLURM_CONF_TEMPLATE = """\
ClusterName={name}
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={scratch}/munge.socket
StateSaveLocation={scratch}/state
SlurmdSpoolDir={scratch}/spool
SlurmctldPidFile={scratch}/slurmctld.pid
SlurmdPidFile={scratch}/slurmd.pid
SlurmctldLogFile={scratch}/slurmctld.log
SlurmdLogFile={scratch}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
# Finished jobs stay visible to squeue for 5 min: the plugin's squeue status
# command needs that (it falls back to sacct, which hangs here, below 3 x
# its initial status-check interval).
MinJobAge=300
# scancel: SIGKILL 2 s after SIGTERM instead of 30 s, so teardown is quick.
KillWait=2
# Take CPUs/RealMemory below as given, even above the hardware: the test
# jobs are mostly start-up latency, so overcommitting the cores is harmless
# and saves status-poll rounds.
SlurmdParameters=config_overrides
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN
PartitionName={partition} Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""


class ClusterUnavailable(RuntimeError):
    """This machine cannot host the test cluster; the message says why."""


def ensure_packages(install_timeout: float = 900.0) -> None:
    """Make sure SLURM, munge and the executor plugin are installed (tests/installs.py: apt-get,
    pip, only when something is missing).  Raises ClusterUnavailable when not root, when
    apt-get/pip are absent or fail."""
    if os.geteuid() != 0:
        raise ClusterUnavailable("a test SLURM needs root (daemons run as SlurmUser=root)")
    why = (apt_install(("slurm-wlm", "munge"), DAEMONS + CLIENTS + ("munge",), install_timeout)
           or pip_install(PLUGIN_PACKAGE, PLUGIN_MODULE, install_timeout))
    if why:
        raise ClusterUnavailable(why)
    if not Path("/etc/munge/munge.key").is_file():
        raise ClusterUnavailable("/etc/munge/munge.key missing (the munge package creates it)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mem_mb() -> int:
    """90 % of MemTotal in MB: the node's memory as SLURM will hand it out."""
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(int(line.split()[1]) / 1024 * 0.9)
    return 1000


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purposes.
    with contextlib.suppress(OSError):
        if Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z":
            return False
    return True


class SlurmCluster:
    """One-node SLURM (munged + slurmctld + slurmd) living in ``scratch``.

    ``cpus`` is the node's CPU count as SLURM sees it (may exceed the hardware).
    """

    def __init__(self, scratch: Path, cpus: int = 4):
        self.scratch = Path(scratch)
        self.cpus = cpus
        self.conf = self.scratch / "slurm.conf"
        self.env = dict(os.environ, SLURM_CONF=str(self.conf))
        self.name = "dpc" + secrets.token_hex(4)  # unique: marks this cluster's processes
        self._claimed_etc = False
        self._started: list[tuple[str, Path]] = []  # (daemon, pid file), start order

    # -- life cycle -------------------------------------------------------
    @classmethod
    @contextlib.contextmanager
    def started(cls, cpus: int = 4, timeout: float = 30.0):
        """Context manager: a running cluster in a fresh scratch folder, always stopped."""
        ensure_packages()
        scratch = Path(tempfile.mkdtemp(prefix="dpc-slurm-"))
        cluster = cls(scratch, cpus)
        try:
            cluster.start(timeout)
            yield cluster
        finally:
            cluster.stop()
            shutil.rmtree(scratch, ignore_errors=True)

    def start(self, timeout: float = 30.0) -> None:
        """Write the config, start the daemons, wait until the node is idle."""
        for sub in ("state", "spool"):
            (self.scratch / sub).mkdir(parents=True, exist_ok=True)
        host = socket.gethostname().split(".")[0]
        self.conf.write_text(SLURM_CONF_TEMPLATE.format(
            name=self.name, host=host, scratch=self.scratch, cpus=self.cpus, mem_mb=_mem_mb(),
            ctld_port=_free_port(), slurmd_port=_free_port(), partition=PARTITION))
        (self.scratch / "owner.pid").write_text(f"{os.getpid()}\n")
        self._claim_etc_conf()
        s = self.scratch
        self._daemon("munged", s / "munged.pid", [
            "munged", "--force", f"--socket={s}/munge.socket", f"--pid-file={s}/munged.pid",
            f"--log-file={s}/munged.log", f"--seed-file={s}/munged.seed"])
        self._daemon("slurmctld", s / "slurmctld.pid", ["slurmctld", "-f", str(self.conf)])
        self._daemon("slurmd", s / "slurmd.pid", ["slurmd", "-f", str(self.conf), "-N", host])
        deadline = time.monotonic() + timeout
        state = ""
        while time.monotonic() < deadline:
            with contextlib.suppress(subprocess.TimeoutExpired):
                state = self.run(["sinfo", "-h", "-N", "-o", "%T"], timeout=5).stdout.strip()
            if state == "idle":
                return
            time.sleep(0.2)
        raise ClusterUnavailable(
            f"node not idle after {timeout:.0f} s (sinfo: {state!r}); {self._log_tails()}")

    def _claim_etc_conf(self) -> None:
        """Symlink /etc/slurm/slurm.conf to our config, unless a config exists.

        A symlink into a ``dpc-slurm-*`` scratch folder whose owning process
        is gone is what a test run killed without teardown (SIGKILL) left
        behind: that orphaned cluster is stopped (its jobs, its daemons by
        their pid files, its processes) and the symlink replaced.
        """
        if ETC_CONF.is_symlink():
            other = Path(os.readlink(ETC_CONF)).parent
            if other.name.startswith("dpc-slurm-") and self._orphaned(other):
                SlurmCluster.adopt(other).stop()
                shutil.rmtree(other, ignore_errors=True)
                with contextlib.suppress(FileNotFoundError):
                    ETC_CONF.unlink()
        ETC_CONF.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.symlink(self.conf, ETC_CONF)  # atomic: fails if anything is there
        except FileExistsError:
            hint = ""
            if ETC_CONF.is_symlink() and Path(os.readlink(ETC_CONF)).parent.name.startswith("dpc-slurm-"):
                other = Path(os.readlink(ETC_CONF)).parent
                hint = f" (the test cluster of a running test, pid {self._pid(other / 'owner.pid')})"
            raise ClusterUnavailable(f"{ETC_CONF} already exists{hint}; not replacing it")
        self._claimed_etc = True

    @classmethod
    def _orphaned(cls, scratch: Path) -> bool:
        """Its owner process is gone (without an owner file: its controller is)."""
        owner = scratch / "owner.pid"
        return cls._pid(owner if owner.exists() else scratch / "slurmctld.pid") is None

    @classmethod
    def adopt(cls, scratch: Path) -> "SlurmCluster":
        """The cluster an earlier, vanished owner left in ``scratch``, ready for stop()."""
        cluster = cls(scratch)
        with contextlib.suppress(OSError):
            for line in cluster.conf.read_text().splitlines():
                if line.startswith("ClusterName="):
                    cluster.name = line.split("=", 1)[1].strip()
        cluster._started = [(d, scratch / f"{d}.pid") for d in DAEMONS]
        cluster._claimed_etc = True
        return cluster

    def _release_etc_conf(self) -> None:
        if self._claimed_etc and ETC_CONF.is_symlink() and os.readlink(ETC_CONF) == str(self.conf):
            ETC_CONF.unlink()
        self._claimed_etc = False

    def _daemon(self, name: str, pidfile: Path, cmd: list[str]) -> None:
        """Start a self-daemonising daemon; wait for its pid file."""
        try:
            done = run_captured(cmd, timeout=20, env=self.env)
        except subprocess.TimeoutExpired:
            raise ClusterUnavailable(f"{name} did not detach within 20 s; {self._log_tails()}")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not self._pid(pidfile):
            time.sleep(0.05)
        if self._pid(pidfile) is None:
            raise ClusterUnavailable(
                f"{name} failed to start (exit {done.returncode}: {done.stderr.strip()[-300:]}); "
                f"{self._log_tails()}")
        self._started.append((name, pidfile))

    @staticmethod
    def _pid(pidfile: Path) -> int | None:
        with contextlib.suppress(OSError, ValueError, IndexError):  # empty while being written
            pid = int(pidfile.read_text().split()[0])
            if _pid_alive(pid):
                return pid
        return None

    def stop(self, timeout: float = 20.0) -> list[str]:
        """Cancel all jobs, stop the daemons this object started, reap strays.
        Idempotent.

        Returns the command lines of stray processes that had to be killed
        (empty when the cluster shut down cleanly).
        """
        if any(name == "slurmctld" and self._pid(pidfile) for name, pidfile in self._started):
            with contextlib.suppress(subprocess.TimeoutExpired, RuntimeError):
                self.cancel_all(timeout=timeout)
        for name, pidfile in reversed(self._started):
            pid = self._pid(pidfile)
            if pid is None:
                continue
            os.kill(pid, signal.SIGTERM)
            deadline = time.monotonic() + timeout
            while _pid_alive(pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            if _pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
        self._started.clear()
        strays = self._kill_strays()
        self._release_etc_conf()
        return strays

    def _kill_strays(self) -> list[str]:
        """SIGKILL every process whose environment names this cluster."""
        markers = {f"SLURM_CONF={self.conf}".encode(), f"SLURM_CLUSTER_NAME={self.name}".encode()}
        killed = []
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit() or int(proc.name) == os.getpid():
                continue
            with contextlib.suppress(OSError):
                if markers & set((proc / "environ").read_bytes().split(b"\0")):
                    cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                    os.kill(int(proc.name), signal.SIGKILL)
                    killed.append(cmdline.strip())
        return killed

    # -- client side ------------------------------------------------------
    def run(self, cmd: list[str], timeout: float = 30.0) -> subprocess.CompletedProcess:
        """Run a SLURM client command against this cluster."""
        return run_captured(cmd, timeout, env=self.env)

    def jobs(self) -> list[str]:
        """Ids of all jobs the controller still lists as pending/running/completing."""
        out = self.run(["squeue", "-h", "-o", "%i %T"], timeout=10)
        if out.returncode != 0:
            raise RuntimeError(f"squeue failed: {out.stderr.strip()}")
        return [line.split()[0] for line in out.stdout.splitlines()
                if line.split()[1] in ("PENDING", "RUNNING", "COMPLETING", "CONFIGURING", "SUSPENDED")]

    def cancel_all(self, timeout: float = 20.0) -> None:
        """scancel every job of this cluster and wait until none is active."""
        deadline = time.monotonic() + timeout
        while (ids := self.jobs()) and time.monotonic() < deadline:
            self.run(["scancel", *ids], timeout=10)
            time.sleep(0.2)

    def _log_tails(self, lines: int = 5) -> str:
        parts = []
        for name in ("munged", "slurmctld", "slurmd"):
            log = self.scratch / f"{name}.log"
            if log.is_file():
                tail = log.read_text(errors="replace").strip().splitlines()[-lines:]
                parts.append(f"{name}.log: " + " | ".join(tail))
        return "; ".join(parts) or "no daemon logs"
