"""Shared helpers for the material-model tests: cards and single-point calls."""
from __future__ import annotations

import math

import numpy as np

from solver.card import load_material
from solver.material import pack

RING = "config/ring-material.yaml"


def ring_card(**overrides):
    """The ring's card (config/ring-material.yaml) with some keys replaced."""
    data = load_material(RING).to_dict()
    data.update(overrides)
    return load_material(data)


def call(card, de, sig_n, ev_n, density=5.0, substeps=0):
    """One material update of a single point from (sig_n, ev_n) by de; returns the PointUpdate."""
    from solver.material import update

    return update(pack(card), np.atleast_2d(de), np.atleast_2d(sig_n), np.array([ev_n]),
                  np.zeros((1, 6)), np.array([density]), substeps=substeps)


def cap_geometry(card, ev, density=5.0):
    """(pb, pa, Y = d + pa tan beta, p_tan, p_apex) of the card at ev_pl and density."""
    d = card.parameter("d", density)
    beta = math.radians(card.parameter("beta", density))
    R = card.parameter("R", density)
    pb = card.pb(ev)
    pa = (pb - R * d) / (1 + R * math.tan(beta))
    Y = d + pa * math.tan(beta)
    return pb, pa, Y, pa - card.alpha * Y * math.sin(beta), -d / math.tan(beta)


def hydrostatic(p):
    return np.array([-p, -p, -p, 0.0, 0.0, 0.0])
