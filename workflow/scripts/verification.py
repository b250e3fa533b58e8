"""Snakemake script: the calibrated parameters on the verification geometry, compared with its map."""
import json

import yaml

from capfit.workflow_io import measurement_source
from solver.atomic_io import write_text_atomic

sm = snakemake  # noqa: F821  (injected by Snakemake)
with open(sm.input.compare) as fh:
    cmp = json.load(fh)
with open(sm.input.calibration) as fh:
    cal = yaml.safe_load(fh)
doc = {"fe_case": sm.params.fe_case, "parameters": cmp["point"], "fe": cmp["fe"], "status": cmp["status"]}
if cmp["status"] == "ok":
    doc.update({k: cmp.get(k) for k in ("r", "ssr", "rmse", "bias", "n")})
    if cmp.get("r_undefined"):
        doc["r_undefined"] = cmp["r_undefined"]
else:
    doc["reason"] = cmp.get("reason")
doc["calibration"] = {k: cal["at_best"].get(k) for k in ("r", "ssr", "rmse")}
doc["measurement"] = measurement_source(sm.params.measurement)
write_text_atomic(sm.output[0], yaml.safe_dump(doc, sort_keys=False))
