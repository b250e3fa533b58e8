"""Measured density maps from micrographs (``python -m capfit measure``, docs/micrographs.md).

:mod:`.manifest`           the photo manifest (CSV) and the registration onto the part section;
:mod:`.imaging`            image analysis of one micrograph: flattening, pore segmentation, quality;
:mod:`.imaging_batch`      a set of photos analysed in a process pool, with set-level checks;
:mod:`.densitymap`         per-photo densities to the map: matching, averaging, exclusion, map.nc;
:mod:`.densitymap_poly`    the 2-D polynomial density map;
:mod:`.densitymap_measure` the measurement stage: manifest + plan -> the measured map.
"""
