"""solver: an axisymmetric finite-strain finite-element solver with the Drucker-Prager Cap model.

Knows nothing of calibration.  Public pieces: :mod:`solver.card` (material
cards), :mod:`solver.material` (the DPC point update), the material-point
driver :mod:`solver.driver`, atomic file output :mod:`solver.atomic_io` (shared with
capfit), and the CLI ``python -m solver``.
"""
__version__ = "0.1.0"
