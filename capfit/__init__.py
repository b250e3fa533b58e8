"""capfit: calibration of the DPC model against measured density maps.

Measurement: :mod:`.measure` (micrographs to the measured map: manifest, image analysis,
density map), :mod:`.synth` (virtual experiments).  Comparison and calibration: :mod:`.compare` (simulated against measured map),
:mod:`.estimate` (Gauss-Newton search and intervals), :mod:`.rsm` (Box-Wilson response
surfaces), :mod:`.labtests` and :mod:`.press` (material tests and press records as
observables), :mod:`.calibration_record` (calibration.yaml and evaluations.csv).  Material
cards: :mod:`.reductions` (from test sheets), :mod:`.abaqus` (ABAQUS keywords and prints).
The workflow's helpers: :mod:`.config_check`, :mod:`.workflow_io`, :mod:`.run_store`,
:mod:`.report_page`, :mod:`.csv_rows`.  Command line: :mod:`.cli` with one ``*_cli`` module
per subcommand.

capfit uses the solver through its public interfaces only: material cards (:mod:`solver.card`),
cases (:mod:`solver.fe.case`), meshing and in-process solves (:mod:`solver.fe.mesh`,
:mod:`solver.fe.solve`; the virtual lab, the lab tests and the press record), results
(:mod:`solver.fe.result`), sections of 3-D results (:mod:`solver.fe3d.section`), the
material-point driver (:mod:`solver.driver`), input validation (:mod:`solver.validation`), the
command line's ``NAME=VALUE`` parser (:mod:`solver.fe.cli`) and atomic output
(:mod:`solver.atomic_io`); never the material routines or element kernels.
"""
__version__ = "0.1.0"
