"""Snakemake script: the identifiability study (capfit.rsm.identifiability) -> summary YAML and plot."""
import json

import yaml

from capfit.measure.densitymap import read_map
from capfit.rsm.identifiability import identifiability, plot_landscapes
from solver.atomic_io import write_text_atomic

sm = snakemake  # noqa: F821  (injected by Snakemake)
compares = []
for path in sm.input.compares:
    with open(path) as fh:
        compares.append(json.load(fh))
try:
    doc, landscapes = identifiability(compares, read_map(sm.input.map), dict(sm.params.truth), dict(sm.params.steps),
                                      dict(sm.params.grid))
except RuntimeError as exc:
    raise SystemExit(str(exc)) from None
write_text_atomic(sm.output.summary, yaml.safe_dump(doc, sort_keys=False))
plot_landscapes(sm.output.plot, dict(sm.params.grid), dict(sm.params.truth), landscapes)
with open(sm.log[0], "w") as log:
    log.write(yaml.safe_dump(doc, sort_keys=False))
