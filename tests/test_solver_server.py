"""When `python -m solver` may go through the warm solver process (solver/server.py); the served
runs themselves are tested on the coarse workflow in tests/test_workflow.py."""
import os

from solver.server import INSIDE, _identity, address, enabled

BASE = {"NUMBA_CACHE_DIR": ".numba_cache/x", "PATH": "/usr/bin"}


def test_only_local_runs_with_a_numba_cache_are_served():
    assert enabled(["run", "case.yaml"], BASE)
    assert not enabled(["run", "case.yaml"], {**BASE, "SLURM_JOB_ID": "17"})      # cluster jobs: their own
    assert not enabled(["run", "case.yaml"], {**BASE, "CAPFIT_SOLVER_SERVER": "0"})
    assert enabled(["run", "case.yaml"], {**BASE, "CAPFIT_SOLVER_SERVER": "1"})
    assert not enabled(["run", "case.yaml"], {"PATH": "/usr/bin"})                  # no cache folder
    assert not enabled(["mesh", "case.yaml"], BASE) and not enabled([], BASE)


def test_the_address_carries_the_identity(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = {**BASE, "NUMBA_CACHE_DIR": "cache", "MKL_NUM_THREADS": "1"}
    me = _identity(env)
    # a relative cache folder and its absolute form are one server
    assert me == _identity({**env, "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert me["env"]["NUMBA_CACHE_DIR"] == os.path.realpath(tmp_path / "cache")
    assert address("cache", me) == address(str(tmp_path / "cache"), me)
    # other thread counts or PYTHONPATH: another server
    for other in ({**env, "MKL_NUM_THREADS": "2"}, {**env, "PYTHONPATH": str(tmp_path)}):
        assert address("cache", _identity(other)) != address("cache", me)
    # variables no library reads at load time do not matter
    assert _identity({**env, "PATH": "/bin", "HOME": "/root"}) == me


def test_a_server_that_does_not_answer_leaves_the_run_to_the_job(tmp_path, monkeypatch):
    """A listener at the address that never answers (a stopped or stuck server): the client gives
    up after the handshake time and runs the command itself (run_remotely returns None)."""
    import socket
    import time

    from solver import server

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SLURM_JOB_ID", raising=False)
    monkeypatch.delenv("CAPFIT_SOLVER_SERVER", raising=False)
    monkeypatch.setattr(server, "HANDSHAKE_S", 0.5)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as mute:
        mute.bind(address(str(tmp_path / "cache"), _identity(os.environ)))
        mute.listen(1)
        t0 = time.monotonic()
        assert server.run_remotely(["run", "case.yaml"]) is None
        assert 0.4 < time.monotonic() - t0 < 10


def test_scripts_are_served_too_but_never_from_inside_a_served_run():
    assert enabled(["script", "/tmp/x.py"], BASE)
    assert not enabled(["script", "/tmp/x.py"], {**BASE, INSIDE: "1"})
    assert not enabled(["run", "case.yaml"], {**BASE, INSIDE: "1"})


def test_a_script_server_is_named_after_its_preloaded_packages_sources(tmp_path, monkeypatch):
    """Servers that preload modules have their own address, which changes with those packages'
    source files (a stale warm process is never reused after an edit)."""
    pkg = tmp_path / "warmpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "steps.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    env = dict(BASE)
    plain, pre = _identity(env), _identity(env, ("warmpkg.steps",))
    assert address("c", plain) != address("c", pre)
    assert pre == _identity(env, ("warmpkg.steps",))
    (pkg / "steps.py").write_text("X = 22\n")          # an edit: another size
    assert address("c", _identity(env, ("warmpkg.steps",))) != address("c", pre)
