"""A warm solver process for FE runs: ``python -m solver run`` without its start-up.

Started in its own process, an FE run spends 1.5 s or more before its first increment, most of it
on imports (numba, xarray with pandas, SciPy's sparse) and on loading the numba kernels from
their cache.  The server pays that once:

- it imports the solver, loads the kernels (the ``solver warm`` run), and listens on an
  abstract unix socket named after its ``NUMBA_CACHE_DIR`` and its identity: the variables read
  when a library loads (``KERNEL_ENV``), the Python executable and the solver's build
  (``solver.build``: version and source hash, as names the numba cache);
- a ``python -m solver run`` that finds it sends its arguments, working directory,
  environment and standard streams (their file descriptors);
- the server forks a child, which runs the command as the client would have, in the client's
  directory, with the client's environment, umask and streams;
- the client waits for the child's exit status and exits with it.

Each run is a fresh fork of the warm process, so no state passes from one run to the next, and
two clients are two children running in parallel.  A client killed (a Snakemake timeout, an
interrupt) closes its connection, and the server kills its child.  A child dies with the
server (``PR_SET_PDEATHSIG``); a client whose server is lost runs the command itself, and
since results are written atomically, a killed child leaves none behind.  A client that finds
no server starts one in the background and runs the command itself.  The server exits after
``CAPFIT_SOLVER_SERVER_IDLE`` seconds (default 30) without a run, or when its cache folder is
gone.

Clients of another identity (other thread counts, another ``PYTHONPATH``, a changed solver)
find, or start, a server of their own; the server still compares each request's identity with
its own and refuses one that differs.  Every run takes its own process instead when
``CAPFIT_SOLVER_SERVER=0``, inside a SLURM job, and off Linux.

The same process serves Python scripts (``run_remotely(["script", path], preload)``: a
Snakemake ``script:`` job's file, run with ``runpy`` in the child): such a server also imports
the modules ``preload`` names before it listens, and their packages' source hash joins its
identity, so the optimiser's steps skip their imports as the FE
runs do.  The solver knows nothing of what the scripts are.

This module imports only the standard library until the server itself starts: the client
runs it before anything else.
"""
from __future__ import annotations

import hashlib
import json
import os
import socket
import struct
import sys

#: environment variables read when the kernels or the numerical libraries load: a client whose
#: values differ from the server's runs on its own
KERNEL_ENV = ("NUMBA_CACHE_DIR", "NUMBA_NUM_THREADS", "NUMBA_OPT", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
              "MKL_NUM_THREADS", "PYTHONPATH", "PYTHONHASHSEED")
IDLE_S = 30.0
#: seconds a client waits for the server to accept or refuse its request
HANDSHAKE_S = 20.0
#: the first line a served run writes to its standard error
SERVED = "run in the warm solver process"
#: how a refused run says why (then the names of what differs)
REFUSED = "this run differs from the warm solver process (solver/server.py)"
_HEADER = struct.Struct("!I")
_STATUS = struct.Struct("!i")


def address(cache_dir: str, identity: dict) -> str:
    """The abstract socket's name (no file, no path-length limit) for a numba cache folder and an
    identity (``_identity``): clients of another environment or source have a server of their own."""
    key = json.dumps([os.path.realpath(cache_dir), identity], sort_keys=True)
    return f"\0capfit-solver-{os.getuid()}-{hashlib.sha1(key.encode()).hexdigest()[:24]}"


#: the path-valued ones, compared as real paths (the workflow gives the cache folder relative to
#: the working directory)
_PATH_ENV = ("NUMBA_CACHE_DIR", "PYTHONPATH")


def _identity(env, preload=()) -> dict:
    """What a client must share with the server, as seen from this process's directory; preload:
    the modules a script server imports (their top-level packages' sources join the identity)."""
    values = {k: env.get(k) for k in KERNEL_ENV}
    for k in _PATH_ENV:
        if values[k]:
            values[k] = os.pathsep.join(os.path.realpath(p or ".") for p in values[k].split(os.pathsep))
    from . import build

    out = {"env": values, "python": os.path.realpath(sys.executable), "source": build()}
    if preload:
        out["preload"] = sorted(preload)
        out["preload_source"] = _package_stamps(preload)
    return out


def _package_stamps(modules) -> str:
    """The source hash (solver.atomic_io.sha256_of, as solver.build) of the .py files of the modules'
    top-level packages, found without importing them."""
    import importlib.util
    from pathlib import Path

    from .atomic_io import sha256_of

    files = []
    for top in sorted({m.split(".")[0] for m in modules}):
        spec = importlib.util.find_spec(top)
        for root in (spec.submodule_search_locations or []) if spec else []:
            files += sorted(Path(root).rglob("*.py"))
    return sha256_of(files)


#: set in a served child: a script that asks to be served from inside one runs where it is
INSIDE = "CAPFIT_SOLVER_SERVED"


def enabled(argv, env=os.environ) -> bool:
    """Whether ``python -m solver <argv>`` (or a script, ``["script", path]``) may go through a server."""
    return (bool(argv) and argv[0] in ("run", "script") and env.get("CAPFIT_SOLVER_SERVER", "1") != "0"
            and INSIDE not in env and "SLURM_JOB_ID" not in env and sys.platform.startswith("linux")
            and bool(env.get("NUMBA_CACHE_DIR")))


# ---------------------------------------------------------------------------
# client
# ---------------------------------------------------------------------------
def run_remotely(argv, preload=()) -> int | None:
    """Run ``python -m solver <argv>`` (``argv = ["script", path]``: the Python file path) in the
    warm server: its exit status, or None when it must run in this process (no server, refused,
    or lost; a missing server is started for later runs).  preload: modules the server imports
    before it serves (scripts)."""
    if not enabled(argv):
        return None
    cache = os.environ["NUMBA_CACHE_DIR"]
    preload = tuple(preload)
    me = _identity(os.environ, preload)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.connect(address(cache, me))
    except OSError:
        sock.close()
        _start_server(cache, preload)
        return None
    try:
        umask = os.umask(0o022)     # read it (there is no getter), then put it back
        os.umask(umask)
        request = json.dumps({"argv": list(argv), "cwd": os.getcwd(), "environ": dict(os.environ), "umask": umask,
                              **me}).encode()
        sock.settimeout(HANDSHAKE_S)    # a server that does not answer (stopped, stuck): run here
        socket.send_fds(sock, [_HEADER.pack(len(request)) + request], [0, 1, 2])
        answer = _recv_exactly(sock, 2)
        if answer != b"OK":
            if answer == b"NO":
                size = _recv_exactly(sock, _HEADER.size)
                differs = json.loads(_recv_exactly(sock, _HEADER.unpack(size)[0]) or b"[]") if size else []
                print(f"{REFUSED} in {', '.join(differs)}: it runs in a process of its own",
                      file=sys.stderr, flush=True)
            return None
        import signal

        def _leave(signum, frame):   # the closed connection tells the server to kill the child
            raise SystemExit(128 + signum)

        signal.signal(signal.SIGTERM, _leave)
        sock.settimeout(None)           # the run itself may take as long as it takes
        reply = _recv_exactly(sock, _STATUS.size)
        return None if reply is None else _STATUS.unpack(reply)[0]
    except OSError:
        return None
    finally:
        sock.close()


def _recv_exactly(sock, n: int) -> bytes | None:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def _start_server(cache: str, preload=()) -> None:
    import subprocess

    subprocess.Popen([sys.executable, "-m", "solver.server", cache, *preload], start_new_session=True,
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                     close_fds=True)


# ---------------------------------------------------------------------------
# server
# ---------------------------------------------------------------------------
def serve(cache: str, idle_s: float, preload=()) -> None:
    """Warm up (and import the modules ``preload`` names), then accept runs until idle for idle_s
    seconds or the cache folder is gone."""
    import importlib
    import select
    import signal
    import time

    me = _identity(os.environ, tuple(preload))
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        listener.bind(address(cache, me))      # the address is the lock: one server per cache and identity
    except OSError:
        return
    # warm before listening: a client that comes meanwhile finds no listener and runs itself
    from .cli import main as solver_main
    from .fe import cli as fe_cli
    from .fe import result, solve  # noqa: F401  (imported here once, not in every run)
    from . import mesh_store  # noqa: F401

    with open(os.devnull, "w") as quiet:
        stdout, sys.stdout = sys.stdout, quiet
        try:
            # best effort: what fails here the runs do themselves (and report), instead of every
            # client starting a server that dies
            try:
                fe_cli._warm(None)
            except Exception:
                pass
            for name in preload:
                try:
                    importlib.import_module(name)
                except Exception:
                    pass
        finally:
            sys.stdout = stdout
    # a child's exit wakes the loop at once (its client waits for the status)
    wake_r, wake_w = socket.socketpair()
    wake_w.setblocking(False)
    signal.set_wakeup_fd(wake_w.fileno())
    signal.signal(signal.SIGCHLD, lambda signum, frame: None)
    listener.listen(16)
    children: dict[int, socket.socket] = {}
    last = time.monotonic()
    while True:
        ready, _, _ = select.select([listener, wake_r, *children.values()], [], [], 1.0)
        for s in ready:
            if s is wake_r:
                wake_r.recv(4096)
            elif s is listener:
                conn, _ = listener.accept()
                pid = _accept(conn, me, [listener, wake_r, wake_w], children, solver_main)
                if pid is not None:
                    children[pid] = conn
                last = time.monotonic()
            else:       # a client's connection readable: it has gone
                pid = next(p for p, c in children.items() if c is s)
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            conn = children.pop(pid, None)
            if conn is not None:
                try:
                    conn.sendall(_STATUS.pack(os.waitstatus_to_exitcode(status)))
                except OSError:
                    pass
                conn.close()
            last = time.monotonic()
        if not children and (time.monotonic() - last > idle_s or not os.path.isdir(cache)):
            return


def _differences(me: dict, request: dict) -> list[str]:
    """The names of what a request does not share with the server."""
    names = [k for k in KERNEL_ENV if (request.get("env") or {}).get(k) != me["env"][k]]
    return names + [k for k in ("python", "source", "preload", "preload_source") if request.get(k) != me.get(k)]


def _accept(conn, me, own, children, solver_main) -> int | None:
    """Read one request and fork its child; None when refused (the client then runs itself)."""
    conn.settimeout(10.0)
    fds = []
    try:
        data, fds, _, _ = socket.recv_fds(conn, 1 << 16, 3)
        if len(data) < _HEADER.size or len(fds) != 3:
            raise OSError("bad request")
        size = _HEADER.unpack(data[:_HEADER.size])[0]
        body = data[_HEADER.size:]
        while len(body) < size:
            chunk = conn.recv(size - len(body))
            if not chunk:
                raise OSError("short request")
            body += chunk
        request = json.loads(body)
        differs = _differences(me, request)
        if differs:
            reason = json.dumps(differs).encode()
            conn.sendall(b"NO" + _HEADER.pack(len(reason)) + reason)
            raise OSError("refused")
        conn.sendall(b"OK")
    except (OSError, ValueError):
        for fd in fds:
            os.close(fd)
        conn.close()
        return None
    conn.settimeout(None)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        _child(request, fds, [*own, conn, *children.values()], solver_main)
    for fd in fds:
        os.close(fd)
    return pid


def _child(request, fds, sockets, solver_main) -> None:
    """The forked run: the client's streams, directory and environment, then the command."""
    code = 1
    try:
        import ctypes
        import signal

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG: die with the server
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        for s in sockets:
            s.close()
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        os.umask(int(request.get("umask", 0o022)))   # the files it writes get the job's permissions
        os.environ.clear()
        os.environ.update(request["environ"])
        os.environ[INSIDE] = "1"
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        argv = request["argv"]
        print(f"{SERVED} (pid {os.getppid()}, solver/server.py)", file=sys.stderr, flush=True)
        if argv[0] == "script":
            import runpy

            sys.argv = list(argv[1:])
            runpy.run_path(argv[1], run_name="__main__")
            code = 0
        else:
            sys.argv = [sys.argv[0], *argv]
            code = solver_main(argv)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:       # as Python does: the message to standard error, status 1
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(int(code or 0))


if __name__ == "__main__":
    serve(sys.argv[1], float(os.environ.get("CAPFIT_SOLVER_SERVER_IDLE", IDLE_S)), tuple(sys.argv[2:]))
