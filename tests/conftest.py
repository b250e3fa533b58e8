"""Test order for the two xdist workers (pyproject.toml: a file per worker at a time, in collection
order): the files that run the workflow end to end go first, so that the many short files fill in
around them instead of one long file running alone at the end."""
from __future__ import annotations

#: the longest files, longest first (measured with --durations: about 730, 330, 140 and 90 s)
LONGEST_FIRST = ("test_workflow.py", "test_workflow_inputs.py", "test_slurm.py", "test_estimate_recovery.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))     # stable: the rest keep their order
