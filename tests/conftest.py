"""Suite-wide pytest hooks."""

#: files of end-to-end runs, minutes each: collected first (in this order), so that with
#: ``--dist loadfile`` (one file, one worker) the two workers start on them while the many short
#: files fill the gaps, instead of both heavy files starting last and one worker running the tail
HEAVY = ("test_workflow.py", "test_workflow_inputs.py", "test_slurm.py")


def pytest_collection_modifyitems(config, items):
    def rank(item):
        name = item.path.name
        return HEAVY.index(name) if name in HEAVY else len(HEAVY)

    items.sort(key=rank)      # stable: the order within each file, and of the other files, is kept
