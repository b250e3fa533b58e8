"""The scripts in bench/ still fit the code they measure (they run only by hand, so they rot silently),
and the workflow's scripts the library they call (they run only inside Snakemake jobs).

Each script is imported as a module (its ``main`` not run), and every import it makes -- also those
inside functions -- and every attribute it reads off an imported module (``fe_solve.linear_solver``,
``S._Run.increment``) must resolve; an optional package that is not installed (mumps, pyamg) is
skipped.  bench_fe's measurement point -- the run's linear solver, wrapped -- is run on one increment.
"""
from __future__ import annotations

import ast
import dataclasses
import importlib
import os
import runpy
import sys
from pathlib import Path
from types import ModuleType
from unittest import mock

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
SCRIPTS = sorted(BENCH.glob("*.py"))
PROJECT_PACKAGES = ("capfit", "solver")


@pytest.fixture
def bench_path(monkeypatch):
    """sys.path as when a script runs (its folder first), and sys.path and the environment restored
    after (scripts set thread counts and extend sys.path when imported)."""
    monkeypatch.setattr(sys, "path", [str(BENCH), str(ROOT / "tests"), *sys.path])
    with mock.patch.dict(os.environ):
        yield


def _import(name: str, script: Path):
    """The module ``name``; None for an optional package that is not installed."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        local = (exc.name or "").split(".")[0] in PROJECT_PACKAGES or (BENCH / f"{name}.py").exists()
        if local or exc.name != name.split(".")[0]:
            pytest.fail(f"{script.name}: import {name}: {exc}")
        return None


def _module_bindings(tree: ast.AST, script: Path) -> tuple[dict, list[str]]:
    """({local name: module or object it imports}, problems) over every import in the script."""
    bound, problems = {}, []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                mod = _import(alias.name, script)
                if mod is not None:
                    # "import a.b" binds a; "import a.b as c" binds a.b
                    bound[alias.asname or alias.name.split(".")[0]] = (
                        mod if alias.asname else importlib.import_module(alias.name.split(".")[0]))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module != "__future__":
            mod = _import(node.module, script)
            if mod is None:
                continue
            for alias in node.names:
                if hasattr(mod, alias.name):
                    bound[alias.asname or alias.name] = getattr(mod, alias.name)
                else:
                    try:
                        bound[alias.asname or alias.name] = importlib.import_module(f"{node.module}.{alias.name}")
                    except ModuleNotFoundError:
                        problems.append(f"line {node.lineno}: {node.module} has no {alias.name}")
    # a name also assigned otherwise may hold something else where it is read: not checked
    assigned = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
    return {k: v for k, v in bound.items() if k not in assigned}, problems


def _attribute_problems(tree: ast.AST, bound: dict) -> set[str]:
    """Attributes read off imported modules and classes (``a.b.c``) that they do not have."""
    problems = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        chain, base = [], node
        while isinstance(base, ast.Attribute):
            chain.insert(0, base.attr)
            base = base.value
        if isinstance(node.ctx, ast.Store):     # set, not read: its owner must exist
            chain.pop()
        if not isinstance(base, ast.Name) or base.id not in bound:
            continue
        obj, path = bound[base.id], base.id
        for attr in chain:
            if not isinstance(obj, (type, ModuleType)):
                break
            if not hasattr(obj, attr):
                problems.add(f"line {node.lineno}: {path} has no attribute {attr}")
                break
            obj, path = getattr(obj, attr), f"{path}.{attr}"
    return problems


WORKFLOW_SCRIPTS = sorted((ROOT / "workflow" / "scripts").glob("*.py"))


@pytest.mark.parametrize("script", WORKFLOW_SCRIPTS, ids=[s.stem for s in WORKFLOW_SCRIPTS])
def test_workflow_script_imports_and_its_references_resolve(script, bench_path):
    """Not run (they need Snakemake's ``snakemake`` object): their imports and the attributes they read
    off imported modules resolve, so a name moved in the library fails here, not in a user's run."""
    tree = ast.parse(script.read_text(), filename=str(script))
    bound, problems = _module_bindings(tree, script)
    problems += sorted(_attribute_problems(tree, bound))
    assert not problems, f"{script.name}:\n  " + "\n  ".join(problems)


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_bench_script_imports_and_its_references_resolve(script, bench_path):
    runpy.run_path(str(script), run_name=f"bench_{script.stem}")     # not __main__: main() not run
    tree = ast.parse(script.read_text(), filename=str(script))
    bound, problems = _module_bindings(tree, script)
    problems += sorted(_attribute_problems(tree, bound))
    assert not problems, f"{script.name}:\n  " + "\n  ".join(problems)


def test_bench_fe_counts_the_runs_own_linear_solves_without_changing_the_run(bench_path):
    """bench_fe wraps the run's linear solver (bench/linear_spy.py): one increment of the coarse
    ring through the wrapper factorises with SuperLU, keeps the tangent of the run's size, and gives
    the run the unwrapped solver gives, bit for bit."""
    import bench_fe
    from solver.fe.case import load_case
    from solver.fe.discretisation import Axisymmetric
    from solver.fe.mesh import build_mesh
    from solver.fe.solve import solve

    case = load_case(ROOT / "config" / "tests" / "ring-coarse.yaml")
    case = dataclasses.replace(case, increments=dataclasses.replace(case.increments, max_increments=1))
    mesh = build_mesh(case)
    counted, counter = bench_fe.solve_counting(case, mesh, keep_first=True)
    plain = solve(case, mesh)
    assert counted.n_increments == plain.n_increments == 1
    assert counter.name == "superlu" and counter.solves >= 1
    assert counted.timings["linear_solve"] > 0.0
    assert counter.first_tangent.n == 2 * mesh.n_nodes
    assert np.array_equal(counted.nodes_final, plain.nodes_final)
    assert bench_fe.factor_solve_time(counter.first_tangent, Axisymmetric.permc_spec, repeat=1) > 0.0
