"""End-to-end tests of the calibration workflow on the deliberately coarse case
(config/tests/coarse.yaml: coarse ring and hub, R calibrated with alpha fixed).

They run Snakemake for real in copies of the workflow: a dry run cannot see past a
checkpoint.  FE jobs executed are counted from Snakemake's log.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml
from report_browser import BrowserUnavailable, ensure_browser, headless_chromium
from workflow_helpers import CONFIG, ROOT, RUN_TIMEOUT, executed, results, rules_run, snakemake, snakemake_cmd, workdir

TRUE_R = 0.88


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    wd = workdir(tmp_path_factory.mktemp("coarse"))
    t0 = time.perf_counter()
    log = snakemake(wd)
    seconds = time.perf_counter() - t0
    # kept aside: later tests change this workdir's micrographs
    shutil.copy2(wd / "results/coarse/calibration.yaml", wd / "first-calibration.yaml")
    measured_only(wd, wd.parent / f"{wd.name}-measured")
    return wd, log, seconds


def measured_only(wd: Path, copy: Path):
    """A copy of a finished workdir as it stood before its first FE run: the virtual experiments'
    photos and measured maps, the frozen cases, their meshes and measurement plans, with
    Snakemake's records of them; no FE run, extraction, comparison, optimiser step or report."""
    shutil.copytree(wd, copy, symlinks=True)
    out = copy / "results"
    doomed = [*(d for d in out.glob("runs/*/*") if d.is_dir()), *(d for d in out.glob("plans/*/*") if d.is_dir()),
              *(out / "coarse" / d for d in ("plots", "report")), *(out / "coarse").glob("*.*"),
              *(out / "coarse" / role / d for role in ("calibration", "verification") for d in ("compare", "steps", "mesh_check")),
              copy / "first-calibration.yaml"]
    for path in doomed:
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def test_end_to_end_recovers_R(coarse):
    wd, log, seconds = coarse
    print(f"coarse end-to-end run: {seconds:.1f} s, {len(executed(log, 'fe_run'))} FE jobs")
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    R = cal["parameters"]["R"]
    assert cal["fixed"] == {"alpha": 0.09}
    lo, hi = R["interval_95"]
    # on this coarse case the meshes are far from converged (the map's changes 1.4 -> 0.7 -> 0.35 mm
    # do not shrink): the discretisation allowance decides whether R meets the precision, and the
    # advice says so
    assert R["identifiable"] == (hi - lo <= 2 * cal["precision"]["R"] and lo > 0.01 and hi < 1.5), R
    if not R["identifiable"]:
        assert ("precision" in R["reason"] or "reaches the bounds" in R["reason"]) \
            and "discretisation dominates" in R["advice"], R
    # the truth was computed on the case's own mesh, where the mesh check's second search runs:
    # its estimate is close to the truth (statistical SE about 0.05), the interval covers it,
    # and the interval is dominated by the discretisation allowance
    assert abs(R["value"] - TRUE_R) <= 0.1, R
    assert lo <= TRUE_R <= hi, R
    assert lo <= R["value"] <= hi, R
    assert R["discretisation_95"] > 2 * R["se"], R
    # what each end of the profile interval rests on (the FE runs at the ends, or none needed)
    assert set(R["interval_ends"]) == {"lower", "upper"}, R
    assert all(how.startswith(("confirmed by", "bracketed", "extrapolated beyond", "at the bound", "near the estimate"))
               for how in R["interval_ends"].values()), R
    assert cal["method"] == "gauss_newton" and cal["stopping_reason"].startswith("CONVERGED")
    # the 1.4 mm search may stop at its start (its misfit makes every step small in its own
    # variances); the search on the case's mesh does the work, plus its two runs along the least
    # determined direction for the profile intervals
    assert cal["fe_failed"] == 0 and 2 <= cal["fe_evaluations"] <= 12 and cal["mesh_check_evaluations"] <= 14
    # the mesh check repeated the search on the refined mesh from the coarse estimate
    disc = cal["discretisation"]
    assert cal["mesh_check_evaluations"] >= 2 and disc["refinement"] == 2.0
    assert disc["coarse_estimate"]["R"] + disc["shift"]["R"] == pytest.approx(R["value"], abs=0.02)
    # the allowance is the larger (in noise units) of the two searches' and the third mesh's
    third = disc["third_mesh"]
    two = 1.25 * abs(disc["shift"]["R"])
    assert third["two_searches_half_width_95"]["R"] == pytest.approx(two)
    from_third = abs(third["safety_factor"] * third["shift"]["R"])
    assert R["discretisation_95"] == pytest.approx(from_third if disc["used"] == "third mesh" else two)
    assert R["discretisation_95"] == pytest.approx(max(two, from_third))     # one parameter: the larger
    assert third["safety_factor"] == (1.25 if 0.5 <= third["observed_order"] <= 2.0 else 3.0)
    # the top level's order and factor are those of the allowance reported (an audit: they said the two
    # searches' 1.0 and 1.25 where the third mesh's 0.5 and 3 were used)
    used = third if disc["used"] == "third mesh" else {"order_used": 1.0, "safety_factor": 1.25}
    assert (disc["order"], disc["safety_factor"]) == (used["order_used"], used["safety_factor"])
    rows = (wd / "results/coarse/evaluations.csv").read_text().strip().splitlines()
    assert cal["third_mesh_evaluations"] == 1
    runs = cal["fe_evaluations"] + cal["mesh_check_evaluations"] + cal["third_mesh_evaluations"]
    assert len(rows) - 1 == runs == cal["fe_evaluations_total"]
    assert rows[-1].split(",")[1] == "third_mesh" and rows[-2].split(",")[1] == "mesh_check"
    # the reported estimate is the second search's: the record says why that search stopped too
    assert cal["mesh_check_stopping_reason"].startswith("CONVERGED"), cal["mesh_check_stopping_reason"]
    ver = yaml.safe_load((wd / "results/coarse/verification.yaml").read_text())
    assert ver["status"] == "ok" and ver["parameters"]["R"] == R["value"] and ver["parameters"]["alpha"] == 0.09
    assert ver["measurement"]["kind"] == "virtual experiment", ver["measurement"]   # said so on the first page
    for png in ("maps", "surface", "objective", "verification_maps"):
        assert (wd / f"results/coarse/plots/{png}.png").stat().st_size > 1000
    # every FE job ran a distinct key
    fe = executed(log, "fe_run")
    assert len(fe) == len(set(fe)) == len(results(wd))


def test_second_invocation_runs_nothing(coarse):
    wd, _, _ = coarse
    log = snakemake(wd)
    assert "Nothing to be done" in log
    assert executed(log, "fe_run") == []


def test_fe_jobs_fork_the_warm_solver_process_bit_identical(coarse, tmp_path):
    """Local FE jobs after the first fork the warm solver process (solver/server.py, config
    fe.server): their logs say so, and a served job's command run in a process of its own
    (CAPFIT_SOLVER_SERVER=0) writes the same result, every float variable equal."""
    import xarray as xr

    from solver import build as solver_build
    from solver.server import SERVED

    wd, _, _ = coarse
    runs = sorted(wd.glob("results/runs/*/*/result.nc"))
    served = [r for r in runs if SERVED in (r.parent / "run.log").read_text()]
    assert len(served) >= len(runs) // 2, (len(served), len(runs))
    result = served[-1]
    case, mesh = result.parent.parent / "case.yaml", result.parent.parent / "mesh.nc"
    sets = [w for kv in result.parent.name.split("@") for w in ("--set", kv)]
    env = {**os.environ, "CAPFIT_SOLVER_SERVER": "0", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "NUMBA_CACHE_DIR": str(wd / ".numba_cache" / solver_build())}
    out = tmp_path / "own.nc"
    proc = subprocess.run([sys.executable, "-m", "solver", "run", str(case), "--mesh", str(mesh), *sets, "--quiet",
                           "-o", str(out)], cwd=wd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and SERVED not in proc.stderr, proc.stderr
    with xr.open_dataset(result) as a, xr.open_dataset(out) as b:
        floats = [v for v in a.data_vars if a[v].dtype.kind == "f"]
        assert floats and all(np.array_equal(a[v].values, b[v].values, equal_nan=True) for v in floats)
        assert a.attrs["n_newton_iterations"] == b.attrs["n_newton_iterations"]


def test_optimiser_steps_fork_the_warm_process_and_write_the_same_state(coarse, tmp_path):
    """The optimiser's steps after the first run in the warm process (capfit.served; their logs
    say so); a served step rerun in a process of its own (fe.server false) writes the same state,
    byte for byte."""
    from solver.server import SERVED

    wd, _, _ = coarse
    logs = sorted((wd / "results/coarse/logs/steps").glob("step_*.log"))
    served = [p for p in logs if SERVED in p.read_text()]
    assert len(logs) >= 2 and len(served) >= len(logs) - 1, [p.read_text() for p in logs]
    step = served[-1].stem
    copy = tmp_path / "copy"
    shutil.copytree(wd, copy, symlinks=True)
    (copy / "config/no-server.yaml").write_text("fe: {server: false}\n")
    target = f"results/coarse/calibration/steps/{step}.json"
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "1", target, "--forcerun", target,
                           "--allowed-rules", "calibration_step", "--configfile", CONFIG, "config/no-server.yaml"],
                          cwd=copy, capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    assert executed(proc.stdout + proc.stderr, "calibration_step") == [target]
    assert SERVED not in (copy / f"results/coarse/logs/steps/{step}.log").read_text()
    assert (copy / target).read_bytes() == (wd / target).read_bytes()


def test_a_step_past_where_the_search_stopped_carries_its_state_over(coarse, tmp_path):
    """A rerun whose search stops sooner than the earlier run's can keep a step past the new stop in
    Snakemake's DAG (seen in a bench rerun after changed inputs): such a step, asked for here
    directly, writes the stopped search's state instead of failing the workflow with "no pending
    points: the optimiser is done"."""
    wd, _, _ = coarse
    states = sorted((wd / "results/coarse/calibration/steps").glob("step_*.json"),
                    key=lambda p: int(p.stem.split("_")[1]))
    last = json.loads(states[-1].read_text())
    assert last["done"], states[-1]
    copy = tmp_path / "copy"
    shutil.copytree(wd, copy, symlinks=True)
    k = len(states)
    target = f"results/coarse/calibration/steps/step_{k}.json"
    proc = subprocess.run(snakemake_cmd(target), cwd=copy, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    assert executed(proc.stdout + proc.stderr, "calibration_step") == [target]
    after = json.loads((copy / target).read_text())
    assert after["done"] and after["pending"] == [] and after["evaluations"] == last["evaluations"]
    assert after["stopping_reason"] == last["stopping_reason"]
    assert f"the search had stopped at step {k - 1}" in (copy / f"results/coarse/logs/steps/step_{k}.log").read_text()


def test_a_missing_optimiser_step_makes_the_record_again(coarse, tmp_path):
    """An optimiser step deleted from the chain (by hand, or by the recovery of a damaged run): the
    record is made again from the chain, with today's config (precision changed here), by the
    calibration target as well.  Before, Snakemake took calibration.yaml as done ("Nothing to be
    done") and it kept the old precision."""
    wd, _, _ = coarse
    copy = tmp_path / "copy"
    shutil.copytree(wd, copy, symlinks=True)
    (copy / "results/coarse/calibration/steps/step_0.json").unlink()
    cfg = yaml.safe_load((copy / CONFIG).read_text())
    cfg["calibration"]["precision"] = {"R": 0.25}
    (copy / "config/tests/precision.yaml").write_text(yaml.safe_dump(cfg))
    proc = subprocess.run(snakemake_cmd("results/coarse/calibration.yaml", config="config/tests/precision.yaml"),
                          cwd=copy, capture_output=True, text=True, timeout=RUN_TIMEOUT)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "calibration/steps/step_0.json is missing; removed, and made again" in out, out[-3000:]
    assert not executed(out, "fe_run"), "the FE runs are all there"
    cal = yaml.safe_load((copy / "results/coarse/calibration.yaml").read_text())
    assert cal["precision"] == {"R": 0.25}
    # the same estimate from the same runs
    first = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    assert cal["parameters"]["R"]["value"] == first["parameters"]["R"]["value"]


def test_a_run_deleted_from_the_last_step_with_its_mesh_cut_short_is_made_again(coarse, tmp_path):
    """An FE run of the search's last step deleted and its case key's mesh.nc cut short (a full disk):
    the recovery removes the step that compared the run, which leaves no gap in the chain, but its last
    step present has not stopped, so the record is made again (before, Snakemake said "Nothing to be
    done" and kept it); the mesh is moved aside and built again (before, the FE job failed on it and
    the workflow stopped), the run recomputed, and the estimate is the same."""
    wd, _, _ = coarse
    copy = tmp_path / "copy"
    shutil.copytree(wd, copy, symlinks=True)
    steps = sorted((copy / "results/coarse/calibration/steps").glob("step_*.json"), key=lambda p: int(p.stem[5:]))
    compared = json.loads(steps[-1].read_text())["compared_results"]
    run = copy / compared[0]
    run.unlink()
    mesh = run.parent.parent / "mesh.nc"
    good = mesh.read_bytes()
    mesh.write_bytes(good[:3000])
    proc = subprocess.run(snakemake_cmd("results/coarse/calibration.yaml"), cwd=copy, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert f"calibration/steps/{steps[-1].name} is missing; removed, and made again" in out, out[-3000:]
    assert "mesh.nc: damaged, not readable" in out and "built again for the next run of its key" in out, out[-3000:]
    assert run.exists() and executed(out, "mesh") and executed(out, "calibration")
    (tmp_path / "mesh_before.nc").write_bytes(good)
    with xr.open_dataset(tmp_path / "mesh_before.nc") as old, xr.open_dataset(mesh) as rebuilt:
        for v in old.data_vars:              # the mesher is deterministic: the old runs stay valid
            assert np.array_equal(old[v].values, rebuilt[v].values), v
    cal = yaml.safe_load((copy / "results/coarse/calibration.yaml").read_text())
    first = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    assert cal["parameters"]["R"]["value"] == first["parameters"]["R"]["value"]


def test_a_changed_fixed_value_names_no_damaged_run(coarse, tmp_path):
    """calibration.fixed changed: the check for damaged runs at start finds none.  Before, it read the
    steps' points with today's fixed value, named runs that never were as "missing" and, outside a
    dry run, removed the steps that had compared them (a rerun audit: changed and changed back, the
    record kept the changed value)."""
    wd, _, _ = coarse
    copy = tmp_path / "copy"
    shutil.copytree(wd, copy, symlinks=True)
    cfg = yaml.safe_load((copy / CONFIG).read_text())
    cfg["calibration"]["fixed"] = {"alpha": 0.1}
    (copy / "config/tests/alpha.yaml").write_text(yaml.safe_dump(cfg))
    steps = sorted(p.name for p in (copy / "results/coarse/calibration").glob("*/step_*.json"))
    proc = subprocess.run(snakemake_cmd("-n", "results/coarse/calibration.yaml", config="config/tests/alpha.yaml"),
                          cwd=copy, capture_output=True, text=True, timeout=RUN_TIMEOUT)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "recomputed" not in out, [line for line in out.splitlines() if "recomputed" in line][:5]
    assert executed(out, "calibration_step"), "the new fixed value starts a new search"
    assert sorted(p.name for p in (copy / "results/coarse/calibration").glob("*/step_*.json")) == steps


def _server_children(server_pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == server_pid:
            kids.append(int(stat.parent.name))
    return kids


def test_warm_solver_process_kills_an_abandoned_run_and_keeps_environments_apart(coarse, tmp_path):
    """A served job killed mid-run (as by a Snakemake timeout) takes its run with it: the child
    is gone and no result written.  A served run writes with the job's umask.  Jobs whose thread settings differ from the server's are never
    served by it: they get a server of their own."""
    from solver import build as solver_build
    from solver.server import REFUSED, SERVED

    wd, _, _ = coarse
    env = {**os.environ, "CAPFIT_SOLVER_SERVER": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_CACHE_DIR": str(wd / ".numba_cache" / solver_build())}
    quick = [sys.executable, "-m", "solver", "run", "config/tests/ring-coarse.yaml", "--quiet"]
    for attempt in range(30):     # the first run may start the server and run itself
        proc = subprocess.run([*quick, "-o", str(tmp_path / f"quick{attempt}.nc")], cwd=wd, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        if SERVED in proc.stderr:
            break
        time.sleep(1.0)
    assert SERVED in proc.stderr, proc.stderr
    server = int(re.search(r"\(pid (\d+)", proc.stderr).group(1))
    # the job's umask, not the server's, sets the result's permissions
    private = tmp_path / "private.nc"
    proc = subprocess.run([*quick, "-o", str(private)], cwd=wd, env=env, capture_output=True, text=True,
                          timeout=300, preexec_fn=lambda: os.umask(0o077))
    assert proc.returncode == 0 and SERVED in proc.stderr, proc.stderr
    assert private.stat().st_mode & 0o777 == 0o600
    # the server's own check: a request at its address whose identity differs is refused, with the reason
    import json
    import socket

    from solver import server as warm

    me = json.loads(subprocess.run(    # as a client in the workflow's folder sees it
        [sys.executable, "-c", "import json, os; from solver.server import _identity; print(json.dumps(_identity(os.environ)))"],
        cwd=wd, env=env, capture_output=True, text=True, check=True).stdout)
    forged = json.dumps({"argv": ["run"], "cwd": str(wd), "environ": env,
                         **{**me, "env": {**me["env"], "MKL_NUM_THREADS": "3"}}}).encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock, open(os.devnull, "w") as null:
        sock.connect(warm.address(env["NUMBA_CACHE_DIR"], me))
        socket.send_fds(sock, [warm._HEADER.pack(len(forged)) + forged], [null.fileno()] * 3)
        assert warm._recv_exactly(sock, 2) == b"NO"
        size = warm._HEADER.unpack(warm._recv_exactly(sock, warm._HEADER.size))[0]
        assert json.loads(warm._recv_exactly(sock, size)) == ["MKL_NUM_THREADS"]
    # a run of some seconds (the default ring), abandoned after its first increments
    out, err = tmp_path / "abandoned.nc", tmp_path / "abandoned.err"
    with open(err, "w") as stream:
        client = subprocess.Popen([sys.executable, "-m", "solver", "run", "config/cases/ring.yaml", "-o", str(out)],
                                  cwd=wd, env=env, stdout=stream, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while (not re.search(r"^increment +3 ", err.read_text(), re.M) and time.monotonic() < deadline
               and client.poll() is None):
            time.sleep(0.05)
        assert SERVED in err.read_text() and client.poll() is None, err.read_text()
        assert _server_children(server), "the served run is not the server's child"
        client.send_signal(signal.SIGTERM)
        client.wait(timeout=30)
    deadline = time.monotonic() + 10
    while _server_children(server) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _server_children(server)
    time.sleep(1.0)
    assert not out.exists()
    # other thread settings: never served by that server; the first such run runs on its own and
    # starts a server of their own
    other = {**env, "MKL_NUM_THREADS": "2"}
    proc = subprocess.run([*quick, "-o", str(tmp_path / "own.nc")], cwd=wd, env=other,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and SERVED not in proc.stderr, proc.stderr
    for attempt in range(30):
        proc = subprocess.run([*quick, "-o", str(tmp_path / f"other{attempt}.nc")], cwd=wd, env=other,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0 and REFUSED not in proc.stderr, proc.stderr
        if SERVED in proc.stderr:
            break
        time.sleep(1.0)
    assert SERVED in proc.stderr, proc.stderr
    assert int(re.search(r"\(pid (\d+)", proc.stderr).group(1)) != server


@pytest.fixture(scope="module")
def browser():
    t0 = time.perf_counter()
    try:
        ensure_browser()
    except BrowserUnavailable as why:
        pytest.skip(f"cannot check the report in a browser here: {why}")
    print(f"browser ready in {time.perf_counter() - t0:.1f} s (installs included)")
    with headless_chromium() as driver:
        yield driver


def declared_captions() -> list[tuple[re.Pattern, Path]]:
    """(pattern of the output path, caption file) of every report() output of the workflow's rules."""
    declared = re.findall(r'report\(\s*f"\{OUT\}/([^"]+)",\s*caption="\.\./report/([^"]+)"',
                          "".join(p.read_text() for p in (ROOT / "workflow/rules").glob("*.smk")))
    assert declared, "no report() outputs found in workflow/rules"
    return [(re.compile(re.sub(r"\\\{\\\{\w+\\\}\\\}", "[^/]+", re.escape(path))),
             ROOT / "workflow/report" / caption) for path, caption in declared]


# the widths of the page's images (of those with the given src), once all of them have loaded or failed
IMAGE_WIDTHS = ("const imgs = [...document.images].filter(i => !arguments[0] || i.src === arguments[0]);"
                " return imgs.length && imgs.every(i => i.complete) ? imgs.map(i => i.naturalWidth) : null")


def shows(text: str, value: float) -> bool:
    """The page's number `text` is `value` rounded to the digits it shows (three at least)."""
    digits = len(text.lstrip("+-").replace(".", "").lstrip("0"))
    return digits >= 3 and float(text) == float(f"{value:.{digits}g}")


def test_report_in_a_browser(coarse, browser):
    """snakemake --report of the coarse run, opened in headless Chromium: no console error, the first
    page shows every calibrated value, interval and identifiability from calibration.yaml, every
    figure loads, and every result shows the caption its rule declares."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    wd = coarse[0]
    t0 = time.perf_counter()
    snakemake(wd, "--report", "report.html")
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    browser.get((wd / "report.html").as_uri())
    wait = WebDriverWait(browser, 30)
    first_page = wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "#app .document"))[0]
    assert "System Message" not in first_page.text, first_page.text
    for name, p in cal["parameters"].items():
        cells = [c.text for c in first_page.find_elements(By.XPATH, f".//table//tr[td[1]='{name}']/td")]
        assert len(cells) >= 4, f"no row of {name} in the first page's table: {first_page.text[:2000]}"
        lo, hi = cells[2].split(" to ")
        assert shows(cells[1], p["value"]) and shows(lo, p["interval_95"][0]) and shows(hi, p["interval_95"][1]), cells
        assert cells[3] == {True: "yes", False: "no"}.get(p["identifiable"], "not assessed"), cells
    assert len(first_page.find_elements(By.TAG_NAME, "img")) >= 3     # maps, search path, verification
    assert all(w > 0 for w in wait.until(lambda d: d.execute_script(IMAGE_WIDTHS, None))), \
        "a figure of the first page did not load"

    shown = browser.execute_script("return Object.keys(results)")
    made = {str(p.relative_to(wd)) for p in (*wd.glob("results/coarse/plots/*.png"), *wd.glob("results/coarse/*/map.png"))}
    assert made and made <= set(shown), f"results missing from the report: {made - set(shown)}"
    captions = declared_captions()

    def caption_shown(d):
        items = d.find_elements(By.CSS_SELECTOR, "li.prose-invert")
        return " ".join(items[0].text.split()) if items else None

    for path in shown:
        caption = next((c for pattern, c in captions if pattern.fullmatch(path.removeprefix("results/coarse/"))), None)
        assert caption is not None, f"{path}: no report() declaration with a caption"
        declared = " ".join(caption.read_text().replace("``", "").split())
        # what the report's own links do; then the result's view button, as a user would
        browser.execute_script("app.showResultInfo(arguments[0])", path)
        try:
            wait.until(lambda d: caption_shown(d) == declared)
        except TimeoutException:
            pytest.fail(f"{path}: caption {caption_shown(browser)!r}, declared in {caption.name}: {declared!r}")
        if path.endswith(".png"):
            browser.find_element(By.XPATH, "//li[contains(@class, 'prose-invert')]/ancestor::ul[1]//a[@type='button']").click()
            uri = browser.execute_script("return results[arguments[0]].data_uri", path)
            assert all(w > 0 for w in wait.until(lambda d: d.execute_script(IMAGE_WIDTHS, uri))), f"{path} did not load"
    errors = [m for m in browser.get_log("browser") if m["level"] == "SEVERE"]
    assert not errors, errors
    print(f"report in the browser: {time.perf_counter() - t0:.1f} s, {len(shown)} results")


def test_damaged_and_deleted_runs_are_recomputed_by_a_rerun(coarse, tmp_path):
    """A finished result.nc truncated, another deleted: the ordinary rerun names both, sets the
    damaged one aside, recomputes exactly those two FE runs, and the calibration is unchanged."""
    wd = tmp_path / "wd"
    shutil.copytree(coarse[0], wd, symlinks=True)
    used = sorted(results(wd))
    damaged, deleted = wd / used[0], wd / used[-1]
    damaged.write_bytes(damaged.read_bytes()[:20000])
    deleted.unlink()
    # and a comparison and an extraction cut short themselves (they broke the plots and the
    # verification's correlation with a traceback, a rerun audit)
    comparison = sorted((wd / "results/coarse").glob("*/compare/*/*.json"))[0]
    comparison.write_text(comparison.read_text()[:50])
    extraction = sorted((wd / "results/plans").glob("*/*/*.nc"))[-1]
    extraction.write_bytes(extraction.read_bytes()[:3000])
    plan = sorted((wd / "results/plans").glob("*/plan.json"))[0]
    plan_text = plan.read_text()
    plan.write_text(plan_text[:40])         # written only when absent: every later step failed on it
    t0 = time.perf_counter()
    log = snakemake(wd)
    for cut in (comparison, extraction):
        assert f"{cut.relative_to(wd)}: not readable" in log and cut.exists(), log[-3000:]
    assert f"{plan.relative_to(wd)}: damaged" in log and plan.read_text() == plan_text
    ran = {r: len(executed(log, r)) for r in ("fe_run", "extract", "correlate", "measure", "virtual_experiment", "calibration_step",
                                              "mesh_check_step", "calibration", "verification", "plots")}
    print(f"rerun after damage: {time.perf_counter() - t0:.1f} s, jobs {ran}")
    assert f"FE result {used[0]}: not a readable netCDF file" in log and f"FE result {used[-1]}: missing" in log
    assert sorted(executed(log, "fe_run")) == sorted(used[i] for i in (0, -1))
    assert (wd / (used[0] + ".damaged")).exists() and damaged.exists() and deleted.exists()
    assert (wd / "results/coarse/calibration.yaml").read_text() == \
        (coarse[0] / "results/coarse/calibration.yaml").read_text()
    assert "Nothing to be done" in snakemake(wd)


def test_design_target_predicts_the_reported_interval(coarse):
    """snakemake design: the configured data's predicted half-width is the reported linearised one
    (allowance included), no FE job runs, and the candidates are listed."""
    wd, _, _ = coarse
    log = snakemake(wd, "design")
    assert executed(log, "fe_run") == []
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    des = yaml.safe_load((wd / "results/coarse/design.yaml").read_text())
    R = cal["parameters"]["R"]
    conf = next(r for r in des["rows"] if r["data"] == "configured data")
    assert conf["half_width"]["R"] == pytest.approx(R["linearised_interval_95"][1] - R["value"], rel=1e-6)
    assert len(des["rows"]) > 10 and (wd / "results/coarse/design.csv").read_text().startswith("data,half_width_R")


def test_new_micrographs_recompute_no_fe_key(coarse, tmp_path):
    """Real photos (manifest + plan) replace the demo; then one specimen's photos are replaced
    by new ones copied with old modification times.  The measurement reruns, FE runs only
    for keys never computed; the photos are where the demo's were, so the measurement plan is
    the demo's: the correlations and optimiser steps run again, no extraction of a result that
    was extracted before."""
    wd, _, _ = coarse
    demo = wd / "results/coarse/calibration/micrographs"
    photos = wd / "photos"
    shutil.copytree(demo, photos)
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    cfg["calibration"]["measurement"] = {"manifest": "photos/manifest.csv", "plan": "photos/case.yaml",
                                         "order": 2}
    (wd / "config/tests/photos.yaml").write_text(yaml.safe_dump(cfg))
    before, extracted = results(wd), extractions(wd)
    log = snakemake(wd, config="config/tests/photos.yaml")
    assert executed(log, "measure"), "switching to the photos must rerun the measurement"
    assert not set(executed(log, "fe_run")) & before
    # the photos are the demo's: the map is too, and Snakemake's checksums stop the reruns at it
    assert_extracted_once(wd, log, extracted)
    # new photos of specimen B from another virtual experiment (another seed), old mtimes kept
    other = tmp_path / "other"
    subprocess.run([sys.executable, "-m", "capfit", "synth", str(other), "--field-nc",
                    str(wd / "data/tests/ring-coarse/truth.nc"), "--theoretical-density", "7.85",
                    "--r", "7.35", "11.2", "--z", "15.5", "23.25", "--symmetry", "z_min",
                    "--photo", "0.77", "0.775", "--pixels", "240", "240", "--pore-radius", "5.0",
                    "--specimens", "A", "B", "C", "--seed", "99"], check=True, capture_output=True, timeout=120)
    old = time.time() - 30 * 86400
    for img in other.glob("B_*.png"):
        os.utime(img, (old, old))
        shutil.copy2(img, photos / img.name)
    map_before = (wd / "results/coarse/calibration/map.nc").read_bytes()
    before, extracted = results(wd), extractions(wd)
    log = snakemake(wd, config="config/tests/photos.yaml")
    assert executed(log, "measure"), "new micrographs (old mtimes) must rerun the measurement"
    assert (wd / "results/coarse/calibration/map.nc").read_bytes() != map_before
    fe = executed(log, "fe_run")
    print(f"FE jobs after new micrographs: {len(fe)} (all new keys), extraction jobs "
          f"{len(executed(log, 'extract'))}, correlation jobs {len(executed(log, 'correlate'))}")
    assert not set(fe) & before
    assert executed(log, "calibration_step") and executed(log, "correlate")
    assert_extracted_once(wd, log, extracted)
    # exactly the stages after the photos: the measurement, the correlations, the optimiser and
    # what reports it, and FE runs, meshes and extractions of points never computed
    assert rules_run(log) <= {"measure", "correlate", "calibration_step", "mesh_check_step", "calibration",
                              "fe_run", "mesh", "extract", "verification", "plots", "report_page", "all"}, \
        rules_run(log)


def extractions(wd: Path) -> dict:
    """The FE results extracted at measurement plans: path -> mtime."""
    return {str(p.relative_to(wd)): p.stat().st_mtime_ns for p in (wd / "results/plans").glob("*/*/*.nc")}


def assert_extracted_once(wd: Path, log: str, before: dict):
    """No extraction made before the run was made again, by a job or by an optimiser step."""
    assert not set(executed(log, "extract")) & set(before)
    assert {p: m for p, m in extractions(wd).items() if p in before} == before


def interrupt(wd: Path, sig: int, finished_before: int) -> dict:
    """Start the coarse run (or continue one) and stop it with `sig` once `finished_before` FE runs
    have finished; returns the mtimes of the runs finished by then."""
    log = wd / f"interrupted-{signal.Signals(sig).name}.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(snakemake_cmd("--rerun-incomplete"), cwd=wd, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 300
        while len(results(wd)) < finished_before:
            assert proc.poll() is None, "the run ended before it could be interrupted"
            assert time.time() < deadline, f"no {finished_before} FE runs finished in 300 s"
            time.sleep(0.2)
        finished = {p: (wd / p).stat().st_mtime_ns for p in results(wd)}
        if sig == signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGKILL)   # snakemake and its running jobs, as an OOM kill would
        else:
            proc.send_signal(sig)
        # after SIGINT Snakemake waits for its running jobs (on a loaded machine, a virtual experiment
        # and FE runs: more than the 120 s this waited before, once in a CI run)
        try:
            proc.wait(timeout=300)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"Snakemake still running 300 s after {signal.Signals(sig).name}:\n"
                                 + log.read_text()[-3000:]) from None
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if sig == signal.SIGKILL:
        snakemake(wd, "--unlock")
    return finished


def test_interrupted_run_restarts_with_nothing_lost(coarse, tmp_path):
    """The coarse run, from its measured maps on, stopped with SIGINT once two FE runs have finished,
    restarted with the documented command and killed (SIGKILL, as an OOM kill would) once two more
    have, then restarted to the end: no finished run is recomputed, and the calibration is that of
    the uninterrupted run.  (The virtual experiments are not rerun: they are not what is tested.)"""
    wd = tmp_path / "wd"
    shutil.copytree(coarse[0].parent / f"{coarse[0].name}-measured", wd, symlinks=True)
    assert not results(wd) and not (wd / "results/coarse/calibration.yaml").exists()
    finished = interrupt(wd, signal.SIGINT, 2)
    finished.update(interrupt(wd, signal.SIGKILL, len(finished) + 2))
    snakemake(wd, "--rerun-incomplete")
    for path, mtime in finished.items():
        assert (wd / path).stat().st_mtime_ns == mtime, f"{path} was recomputed"
    ref = yaml.safe_load((coarse[0] / "first-calibration.yaml").read_text())
    got = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    assert got["parameters"] == ref["parameters"] and got["run_key"] == ref["run_key"]
    assert (wd / "results/coarse/verification.yaml").exists()
