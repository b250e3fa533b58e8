"""What a test needs from outside the project, installed by the test itself through the machine's
ordinary package managers (apt-get as root, pip), only when missing.  Each function returns None
when the thing is there, else the reason it is not, which the caller turns into its skip."""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys


def run_captured(cmd, timeout, env=None):
    """subprocess.run with a timeout always, output captured as text."""
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def _last_line(done) -> str:
    return (done.stderr.strip().splitlines() or ["?"])[-1]


def apt_install(packages: tuple[str, ...], binaries: tuple[str, ...], timeout: float) -> str | None:
    """Debian packages providing `binaries` (on PATH afterwards)."""
    missing = [b for b in binaries if shutil.which(b) is None]
    if not missing:
        return None
    what = f"apt-get install {' '.join(packages)}"
    if os.geteuid() != 0:
        return f"{missing} missing and {what} needs root"
    if shutil.which("apt-get") is None:
        return f"{missing} missing and no apt-get to install them"
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    install = ["apt-get", "install", "-y", "-q", *packages]
    try:
        done = run_captured(install, timeout, env=env)
        if done.returncode != 0:  # stale package lists: refresh once
            run_captured(["apt-get", "update", "-q"], timeout, env=env)
            done = run_captured(install, timeout, env=env)
    except subprocess.TimeoutExpired:
        return f"{what}: no answer in {timeout:.0f} s"
    missing = [b for b in binaries if shutil.which(b) is None]
    if done.returncode != 0 or missing:
        return f"{what} failed (no package access?): {_last_line(done)}"
    return None


def pip_install(package: str, module: str, timeout: float) -> str | None:
    """A PyPI package providing `module` (importable afterwards)."""
    if importlib.util.find_spec(module) is not None:
        return None
    try:
        done = run_captured([sys.executable, "-m", "pip", "install", "-q", package], timeout)
    except subprocess.TimeoutExpired:
        return f"pip install {package}: no answer in {timeout:.0f} s"
    importlib.invalidate_caches()
    if done.returncode != 0 or importlib.util.find_spec(module) is None:
        return f"pip install {package} failed (no registry access?): {_last_line(done)}"
    return None
