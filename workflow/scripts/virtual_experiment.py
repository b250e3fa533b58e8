"""Snakemake script: a virtual experiment (synthetic micrographs) of a truth field: a committed
file or the workflow's own truth run (demo.truth_parameters).

The photos, manifest and measurement plan (the registration with the config's edge exclusion)
of capfit.synth, as ``python -m capfit synth`` writes them.
"""
from pathlib import Path

import xarray as xr

from capfit.run_store import quarantine
from capfit.synth import demo_experiment, field_from_netcdf, photo_average_from_netcdf
from solver.fe.case import load_case

sm = snakemake  # noqa: F821  (injected by Snakemake)
demo = sm.params.demo
out = Path(sm.output[0])
try:
    with xr.open_dataset(sm.input.truth, engine="netcdf4") as truth:
        status, message = truth.attrs.get("status"), truth.attrs.get("message", "")
except (OSError, RuntimeError, ValueError) as exc:
    if Path(sm.input.truth).name == "result.nc":     # the workflow's own truth run: recomputed
        moved = quarantine(sm.input.truth)
        raise SystemExit(f"{sm.input.truth}: the truth run's result is damaged ({exc}); moved to {moved}; "
                         "run snakemake again and it is recomputed") from None
    raise SystemExit(f"{sm.input.truth} (config measurement.demo.truth): not a readable netCDF field "
                     f"({exc})") from None
if status is not None and status != "converged":
    # a truth run that did not finish is no truth (its message says why)
    raise SystemExit(f"the truth run {sm.input.truth} did not converge ({status}: {message}); "
                     f"change measurement.demo.truth_parameters or truth_mesh")
rho_th = load_case(sm.input.case).material.theoretical_density
field = sm.input.truth
if sm.params.section is not None:
    # a prismatic part is photographed on its measured section: the truth's density on that plane
    from capfit.compare import on_section
    from solver.fe.result import read_result, write_result

    out.mkdir(parents=True, exist_ok=True)
    field = str(out / "truth_section.nc")
    write_result(on_section(read_result(sm.input.truth), sm.params.section), field)
experiment = demo_experiment(demo, sm.params.exclude, rho_th, field_from_netcdf(field, "density"))
# each photo shows the truth averaged over its footprint, by the extraction's own operator
experiment.photo_average = photo_average_from_netcdf(field, "density")
manifest = experiment.write(out)
with open(sm.log[0], "w") as log:
    log.write(f"{manifest}: {len(experiment.photos())} photos of {field}; truth in {manifest.with_name('truth.csv')}, "
              f"measurement plan in {manifest.with_name('case.yaml')}\n")
