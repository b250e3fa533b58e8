"""solver: an axisymmetric finite-strain finite-element solver with the Drucker-Prager Cap model.

Knows nothing of calibration.  Public pieces: :mod:`solver.card` (material
cards), :mod:`solver.material` (the DPC point update), the material-point
driver :mod:`solver.driver`, atomic file output :mod:`solver.atomic_io` (shared with
capfit), and the CLI ``python -m solver``.
"""
__version__ = "0.1.0"


def build() -> str:
    """Version and source hash of the solver package: part of every FE run key, the name of the
    workflow's numba cache folder (``.numba_cache/<build>``) and the warm solver process's identity."""
    from pathlib import Path

    from .atomic_io import sha256_of

    root = Path(__file__).parent
    return f"{__version__}-{sha256_of(sorted(root.rglob('*.py')), root)[:10]}"
