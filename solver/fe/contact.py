"""Rigid tooling: punches, die wall, core rod and the side faces of neighbouring punches.

Method: exact normal constraints (Lagrange multipliers eliminated as
prescribed dofs), no penalty -- so there is no penetration -- and Coulomb
friction either with elastic slip (the default) or with exact stick:

- a punch face node has its z prescribed to the punch position; with
  ``friction.punch = 'tied'`` its r is held too, otherwise r is governed by
  Coulomb friction against the punch face (below);
- a wall node (die at the outer r, core rod at the inner r, and
  ``side_<k>_<lower|upper>`` faces, which move with punch (k, lower|upper))
  in contact has u_r prescribed to the wall; the contact force is the
  reaction ``N = -side * f_int,r`` (side = +1 for a wall outside the powder,
  -1 inside).  Where N would turn tensile the node is released, and a released
  node that crosses the wall is put back in contact (active set);
- friction, stick: the tangential dof follows the wall (prescribed); slip:
  the tangential residual becomes ``f_t - mu s side f_n`` (the Coulomb force
  ``mu N`` opposing the slip direction s), i.e. a row operation on the
  tangent, which keeps Newton consistent.  A stuck node whose reaction
  exceeds ``mu N`` (relative excess ``STICK_TOL``) slips; a slipping node whose
  slip reverses sticks.  At convergence every slipping node carries exactly
  ``mu N``.  That is exact stick, ``friction.elastic_slip: 0``;
- with ``friction.elastic_slip`` > 0 (the default, ABAQUS/Standard's elastic
  slip, as the prismatic tooling ``solver.fe3d.contact``; the shared return
  mapping is ``solver.fe.friction``) a sticking node is not prescribed: it may
  slip elastically by e and carries ``mu N e / gamma`` up to |e| = gamma
  (``gamma``: the option's fraction of the contact elements' average edge
  length), beyond which it slides with ``mu N``; s is then the signed fraction
  q = e / max(|e|, gamma) in the same row operation, and the tangent gains the
  stiffness ``mu N / gamma`` of a sticking node (``follow_slip``).  Stick or
  slip is a return mapping at every iterate, not an active-set change: with
  exact stick the ring's wall nodes began slipping during unloading one row per
  converged re-solve (docs/cases.md, "What the steps cost").  A tied punch face
  (``friction.punch: tied``) still holds its nodes exactly;
- a node on a punch face and on a wall (or the axis) follows the punch in z
  and the wall in r;
- unloading (``begin_unloading``): the upper punch faces become separable
  contacts (normal z) that retract; tied faces hold their nodes radially
  while in contact; a tied node released that presses into the face again
  within the increment (held it pulls, free it penetrates: the ring on a
  0.1225 mm mesh chattered so until the increment failed) stays in contact
  without friction, the tie let go;
- ejection (``begin_ejection``): every punch moves up by the same travel (the
  part rides on the lower ones, the upper ones keep clear); the die and the
  core rod end at ``die_top``: a wall node above it is released and never comes
  back in contact, so the part springs back as it leaves the die; its die and
  core-rod nodes restart slipping with no direction (below), with elastic slip
  too (the elastic slip of unloading is dropped: the first slip sets it);
- the free part (``begin_free``): the lower punch faces become frictionless
  supports (z held, r free), so the ejected part relaxes radially as it would
  lying on the punch.

Start: every contact node slips with no direction yet (frictionless), so the
first iterate is not pinned at the walls; its first slip sets the direction
(with elastic slip the start is no elastic slip, e = 0, which is as free: no
normal force yet).
The active set follows the iterate during the first Newton iterations and is
checked again at convergence (``update_active_set``); the increment repeats
its iterations when it changes.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
from numba import njit

from .friction import add_tangential_blocks, contact_length, elastic_slip_return, slip_state

#: a stuck node slips when its tangential reaction exceeds mu N by this relative amount
STICK_TOL = 1.0e-9
#: a released node re-enters contact once it crosses the wall by this much (mm): the largest penetration
GAP_TOL = 1.0e-9
#: after pressing, a node re-sticks at most this often in one increment; then it stays slipping
MAX_STICK_FLIPS = 3
#: the 4 edges of a Q4 element (the characteristic contact length of elastic slip)
_Q4_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0))


@njit(cache=True)
def constrain(indptr, data, diag, R, f, t_rows, n_rows, coef, fixed, fixed_du):
    """Row operations on the assembled system (in place), before the linear solve.

    slip rows: ``K[t] -= coef K[n]``, ``R[t] -= coef f[n]`` (t, n: two dofs of one
    node, hence one column pattern); fixed rows: ``K[i] = d_ii e_i`` and
    ``R[i] = -d_ii du_i`` so that ``K du = -R`` prescribes du_i.
    """
    for j in range(t_rows.shape[0]):
        t = t_rows[j]
        n = n_rows[j]
        R[t] -= coef[j] * f[n]
        if data.shape[0] > 0:
            off = indptr[n] - indptr[t]
            for p in range(indptr[t], indptr[t + 1]):
                data[p] -= coef[j] * data[p + off]
    for j in range(fixed.shape[0]):
        i = fixed[j]
        d = 1.0
        if data.shape[0] > 0:
            d = abs(data[diag[i]])
            if d == 0.0:
                d = 1.0
            for p in range(indptr[i], indptr[i + 1]):
                data[p] = 0.0
            data[diag[i]] = d
        R[i] = -d * fixed_du[j]


def node_average(elements, n_nodes):
    """Sparse (n_nodes, n_el) operator: a node's value is the mean of its elements' values."""
    import scipy.sparse as sp

    el = np.asarray(elements, dtype=np.int64)
    inc = sp.csr_matrix((np.ones(el.size), (el.ravel(), np.repeat(np.arange(el.shape[0]), el.shape[1]))),
                        shape=(n_nodes, el.shape[0]))
    return sp.diags(1.0 / np.maximum(inc.sum(axis=1).A1, 1)) @ inc


@dataclass
class Frictional:
    """Nodes in frictional contact: arrays (m,) of node, normal and tangential dof, side (+1/-1),
    kind ('die', 'core_rod', 'side', 'punch'), wall (punch name it moves with, or ''),
    can_separate; state active, stick, slip sign s (with elastic slip: q, the friction force's
    signed fraction of mu N), mu, and the elastic slip (mm) committed (e_n) and at the latest
    iterate (e_1)."""

    node: np.ndarray
    ndof: np.ndarray
    tdof: np.ndarray
    side: np.ndarray
    kind: np.ndarray
    moves_with: np.ndarray
    normal_pos: np.ndarray      # wall position of walls (r, mm); unused for punches
    can_separate: np.ndarray
    active: np.ndarray
    stick: np.ndarray
    s: np.ndarray
    mu: np.ndarray
    e_n: np.ndarray = field(default=None)
    e_1: np.ndarray = field(default=None)

    def __post_init__(self):
        for name in ("e_n", "e_1"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(self.node.size))


class Tooling:
    """The constraints of one mesh and case; targets are updated per increment by ``targets``."""

    #: (n_records,) int8 stick/slip state of each elastic-slip record at the last iterate
    #: (``solver.fe.friction.slip_state``); None with exact stick or before the first iterate
    slip_state = None

    def __init__(self, case, mesh):
        nodes = np.asarray(mesh.nodes, dtype=float)
        self.n_nodes = nodes.shape[0]
        sets = {k: np.asarray(v, dtype=np.int64) for k, v in mesh.node_sets.items()}
        self.punch_names = list(case.punch_names)
        tied = isinstance(case.friction.punch, str)
        mu_punch = 0.0 if tied else float(case.friction.punch)
        # punch ownership: the first punch in canonical order owns a shared node
        owner = {}
        for name in self.punch_names:
            for i in sets.get("punch_" + name, ()):
                owner.setdefault(int(i), name)
        self.punch_nodes = {name: np.array(sorted(i for i, p in owner.items() if p == name), dtype=np.int64)
                            for name in self.punch_names}
        walls = []   # (node, kind, side, r_wall, moves_with)
        r_all = nodes[:, 0]
        for kind, side in (("die", 1.0), ("core_rod", -1.0)):
            for i in sets.get(kind, ()):
                walls.append((int(i), kind, side, r_all[i], ""))
        for sf in getattr(mesh, "side_faces", ()):
            side = 1.0 if sf.tool_outside else -1.0
            for i in np.asarray(sf.nodes, dtype=np.int64):
                walls.append((int(i), "side", side, float(sf.r), sf.punch))
        on_wall = {w[0] for w in walls}
        axis = set(int(i) for i in sets.get("axis", ()))
        fixed_r = set(axis)
        fr_rows = []  # (node, ndof, tdof, side, kind, moves_with, pos, can_sep)
        for i, name in owner.items():
            if tied or i in on_wall or i in axis:
                fixed_r.add(i)
            else:
                side = 1.0 if name.startswith("upper") else -1.0
                fr_rows.append((i, 2 * i + 1, 2 * i, side, "punch", name, np.nan, False))
        for i, kind, side, rw, mw in walls:
            if i in owner:
                continue
            fr_rows.append((i, 2 * i, 2 * i + 1, side, kind, mw, rw, True))
        fr_rows.sort()
        m = len(fr_rows)
        col = list(zip(*fr_rows)) if m else [()] * 8
        self.fr = Frictional(
            node=np.array(col[0], dtype=np.int64), ndof=np.array(col[1], dtype=np.int64),
            tdof=np.array(col[2], dtype=np.int64), side=np.array(col[3], dtype=float),
            kind=np.array(col[4], dtype=object), moves_with=np.array(col[5], dtype=object),
            normal_pos=np.array(col[6], dtype=float), can_separate=np.array(col[7], dtype=bool),
            active=np.ones(m, dtype=bool), stick=np.zeros(m, dtype=bool), s=np.zeros(m), mu=np.zeros(m))
        self.mu_punch = mu_punch
        #: elastic slip at mu N (mm): friction.elastic_slip x the contact elements' average edge length
        #: (0: exact stick)
        self.gamma = case.friction.elastic_slip * contact_length(mesh, self.fr.node, _Q4_EDGES)
        self.fixed_r = np.array(sorted(fixed_r), dtype=np.int64)
        # punch-face nodes on the die or core rod: r held by the wall, until they rise above its top
        die_core = {int(i) for kind in ("die", "core_rod") for i in sets.get(kind, ())}
        self._on_wall_owned = np.array(sorted(i for i in owner if i in die_core), dtype=np.int64)
        self._tied = tied
        self._axis = sorted(axis)
        self._axis_or_wall = sorted(on_wall | axis)
        self._no_friction = np.zeros(m, dtype=bool)
        self.prescribed = dict(self.punch_nodes)   # punch faces whose z is prescribed
        self.retract = {}
        self.eject = 0.0            # ejection travel of every punch over step time 2 -> 3, mm
        self.wall_top = np.inf      # z of the die's and core rod's top edge once ejection starts, mm
        self.free = False           # lower punch faces frictionless supports (the ejected part)
        self._flips = np.zeros(0, dtype=np.int64)   # re-sticks per node in the current increment
        self._left = np.zeros(0, dtype=bool)        # wall nodes that have left the die for good
        self._separated = np.zeros(0, dtype=bool)   # nodes released from a punch face in this increment
        self.case = case
        self.node_punch = owner
        # node -> adjacent elements, for the density a tabulated mu is read at
        self._avg = node_average(mesh.elements, self.n_nodes)

    # ------------------------------------------------------------------
    def punch_z(self, name, t):
        """z (mm) of punch ``name`` at step time t: the case's motion on [0, 1], then (unloading,
        1 < t <= 2) a linear retraction by ``self.retract[name]``, then (ejection, 2 < t <= 3) a
        rise of every punch by ``self.eject``; after 3 (the free part) the punches stay."""
        z = float(self.case.punch_z(name, min(t, 1.0)))
        z += min(max(t - 1.0, 0.0), 1.0) * self.retract.get(name, 0.0)
        return z + min(max(t - 2.0, 0.0), 1.0) * self.eject

    def begin_ejection(self, travel, die_top):
        """From step time 2 every punch rises by ``travel`` (mm) over step time 2 -> 3; the die
        and core rod walls end at ``die_top`` (mm)."""
        self.eject, self.wall_top = float(travel), float(die_top)
        # the part is about to slide up the walls: start them slipping with no direction yet, as at
        # the start of pressing (a stuck wall node would pin the powder above the rising punch)
        fr = self.fr
        walls = (fr.kind == "die") | (fr.kind == "core_rod")
        fr.stick[walls] = False
        fr.s[walls] = 0.0
        fr.e_n[walls] = np.nan          # elastic slip: no direction yet either (follow_slip)

    def begin_free(self):
        """The ejected part on the lower punches: their faces hold z only (frictionless)."""
        self.free = True
        axis = set(self._axis)
        lower = {int(i) for name, idx in self.punch_nodes.items() if name.startswith("lower") for i in idx}
        self.fixed_r = np.array(sorted(i for i in self.fixed_r.tolist() if i not in lower or i in axis),
                                dtype=np.int64)

    def begin_unloading(self, travel):
        """From here on the upper punches retract by travel[name] (mm) over step time 1 -> 2 and
        their face nodes may separate (contact force tensile -> released); a tied face holds its
        nodes radially while they touch.  Lower punches stay where pressing left them."""
        fr = self.fr
        tied = self._tied
        fixed_r = set(self.fixed_r.tolist())
        keep_r = set(self._axis_or_wall)
        new = []
        for name, dz in travel.items():
            self.retract[name] = dz
            idx = self.prescribed[name]
            self.prescribed[name] = np.zeros(0, np.int64)
            for i in idx:
                j = np.flatnonzero((fr.node == i) & (fr.kind == "punch"))
                if j.size:
                    fr.can_separate[j] = True
                    continue
                new.append(int(i))
                if tied and i not in keep_r:
                    fixed_r.discard(int(i))
        self.fixed_r = np.array(sorted(fixed_r), dtype=np.int64)
        if new:
            m = len(new)
            node = np.array(new, dtype=np.int64)
            add = Frictional(node=node, ndof=2 * node + 1, tdof=2 * node, side=np.ones(m),
                             kind=np.full(m, "punch", dtype=object),
                             moves_with=np.array([self.node_punch[i] for i in new], dtype=object),
                             normal_pos=np.full(m, np.nan), can_separate=np.ones(m, dtype=bool),
                             active=np.ones(m, dtype=bool),
                             stick=np.array([tied and i not in keep_r for i in new]), s=np.zeros(m),
                             mu=np.zeros(m))
            for f in fields(Frictional):
                setattr(fr, f.name, np.concatenate([getattr(fr, f.name), getattr(add, f.name)]))
        # a tied face on the axis or a wall: r is fixed there anyway, so no friction row
        self._no_friction = np.isin(fr.node, list(keep_r)) & (fr.kind == "punch")

    def retracted_clear(self) -> bool:
        """True once no face node of a retracting (unloading) punch touches the part."""
        fr = self.fr
        retracting = (fr.kind == "punch") & np.isin(fr.moves_with, list(self.retract))
        return bool(self.retract) and not fr.active[retracting].any()

    def _normal_target(self, sel, t1):
        """Wall position (walls) or punch z at t1 (punch faces) of the selected entries, mm."""
        fr = self.fr
        pos = fr.normal_pos[sel].copy()
        for j, (k, w) in enumerate(zip(fr.kind[sel], fr.moves_with[sel])):
            if k == "punch":
                pos[j] = self.punch_z(w, t1)
        return pos

    def set_friction(self, density_el, rho_th):
        """mu of every frictional node at the start-of-increment relative density of its elements."""
        fr = self.fr
        if fr.node.size == 0:
            return
        rel = (self._avg @ density_el)[fr.node] / rho_th
        for kind in ("die", "core_rod", "side"):
            sel = fr.kind == kind
            if sel.any():
                fr.mu[sel] = self.case.friction.mu(kind, rel[sel])
        # a tied punch face never slips while in contact (only reached during unloading)
        fr.mu[fr.kind == "punch"] = np.inf if self._tied else self.mu_punch
        fr.mu[self._no_friction[:fr.mu.size]] = 0.0
        if self.free:     # the ejected part lies on the lower punches, frictionless
            lower = np.array([k == "punch" and str(w).startswith("lower") for k, w in zip(fr.kind, fr.moves_with)])
            fr.mu[lower] = 0.0

    def targets(self, t0, t1, x_n):
        """Prescribed dofs and their end-of-increment values for the current active set.

        Returns (dofs (k,), values (k,) mm).  t0, t1: step times of the increment.
        """
        dofs, vals = [], []
        for name, idx in self.prescribed.items():
            if idx.size:
                dofs.append(2 * idx + 1)
                vals.append(np.full(idx.size, self.punch_z(name, t1)))
        if self.fixed_r.size:
            idx = self._held_r(x_n)
            dofs.append(2 * idx)
            vals.append(x_n[idx, 0].copy())
        fr = self.fr
        act = fr.active & fr.can_separate
        if act.any():
            dofs.append(fr.ndof[act])
            vals.append(self._normal_target(act, t1))
        st = fr.active & fr.stick
        if st.any():
            nodes = fr.node[st]
            tcomp = fr.tdof[st] - 2 * nodes          # 0 = r, 1 = z
            v = x_n[nodes, tcomp] + self._wall_step(st, t0, t1)
            dofs.append(fr.tdof[st])
            vals.append(v)
        if not dofs:
            return np.zeros(0, np.int64), np.zeros(0)
        return np.concatenate(dofs).astype(np.int64), np.concatenate(vals)

    def _held_r(self, x_n):
        """The nodes whose r is held: ``fixed_r`` less the punch-face nodes on the die or core rod
        that have risen above its top edge (a tied lower punch face still holds its own)."""
        idx = self.fixed_r
        if not np.isfinite(self.wall_top) or not self._on_wall_owned.size:
            return idx
        out = self._on_wall_owned[x_n[self._on_wall_owned, 1] > self.wall_top]
        if self._tied and not self.free:
            out = np.array([i for i in out if not self.node_punch[int(i)].startswith("lower")], dtype=np.int64)
        return idx[~np.isin(idx, out)] if out.size else idx

    def _wall_step(self, sel, t0, t1):
        """Tangential displacement of the wall over the increment for the selected entries (mm)."""
        out = np.zeros(int(sel.sum()))
        mw = self.fr.moves_with[sel]
        kind = self.fr.kind[sel]
        for j, (w, k) in enumerate(zip(mw, kind)):
            if k == "side" and w:
                out[j] = self.punch_z(w, t1) - self.punch_z(w, t0)
        return out

    def _slip(self, x_n, x_1, t0, t1):
        """Tangential motion (m,) mm of every entry over the increment to the iterate x_1, relative to
        its wall (side faces move with their punch)."""
        fr = self.fr
        tcomp = fr.tdof - 2 * fr.node
        return (x_1[fr.node, tcomp] - x_n[fr.node, tcomp]
                - self._wall_step(np.ones(fr.node.size, dtype=bool), t0, t1))

    def _elastic(self):
        """The entries whose friction is elastic slip (gamma > 0, a finite mu: not a tied face)."""
        fr = self.fr
        if self.gamma <= 0.0:
            return np.zeros(fr.node.size, dtype=bool)
        return np.isfinite(fr.mu) & ~fr.stick

    def follow_slip(self, f, x_n, x_1, t0, t1, indptr, indices, data):
        """Elastic slip (``gamma`` > 0; ``solver.fe.friction``): the return mapping of each contact
        node's trial elastic slip e = e_n + slip onto |e| <= gamma sets q = s (|q| <= 1,
        ``slip_rows`` makes the residual ``f_t - mu s side f_n``), and the tangent gains
        ``mu N / gamma`` on the tangential dof of a sticking node (zero sliding: the wall tangent is
        one-dimensional).  Exact stick (gamma 0): nothing to follow, the slip direction is a sign
        whose reversal the active set handles (3-D: ``solver.fe3d.contact.Tooling3D``)."""
        if self.gamma <= 0.0:
            return
        fr = self.fr
        fr.e_1[:] = 0.0                 # out of contact: no elastic slip to keep
        self.slip_state = np.zeros(fr.node.size, dtype=np.int8)
        el = self._elastic() & fr.active
        if not el.any():
            return
        P = fr.mu[el] * fr.side[el] * f[fr.ndof[el]]
        slip = self._slip(x_n, x_1, t0, t1)[el]
        # no direction yet (the start of ejection): frictionless until the node moves; its first slip
        # sets the direction, as if it had slid that way (the exact-stick rule of update_active_set),
        # so that a slip reversing later in the increment sticks
        idx = np.flatnonzero(el)
        fresh = np.isnan(fr.e_n[idx])
        first = fresh & (slip != 0.0)
        fr.e_n[idx[first]] = self.gamma * np.sign(slip[first])
        still = fresh & ~first
        e = np.where(still, 0.0, fr.e_n[idx]) + slip
        q, on, block = elastic_slip_return(e[:, None], P, self.gamma)
        block[still] = 0.0
        fr.s[el] = q[:, 0]
        fr.e_1[el] = self.gamma * q[:, 0]
        self.slip_state[el] = slip_state(q, on & ~still)
        add_tangential_blocks(fr.tdof[el][on, None], block[on], indptr, indices, data)

    def slip_rows(self):
        """(t_rows, n_rows, coef) of the slipping nodes for :func:`constrain`."""
        fr = self.fr
        sl = fr.active & ~fr.stick
        # s = 0 is frictionless, also on a tied face whose tie has let go (mu infinite)
        mu = np.where(fr.s[sl] == 0.0, 0.0, fr.mu[sl])
        return fr.tdof[sl], fr.ndof[sl], mu * fr.s[sl] * fr.side[sl]

    def update_active_set(self, f, x_n, x_1, t0, t1, force_scale, contact=True):
        """Switch contact/release (if ``contact``) and, with exact stick, stick/slip (elastic slip:
        ``follow_slip``'s return mapping); True if anything changed.

        f: (n_dof,) internal force (= the tooling's reaction at constrained dofs), N.
        force_scale: N, forces below ``1e-9 * force_scale`` count as zero.  A released
        node comes back in contact once it crosses the wall by ``GAP_TOL`` (mm), slipping.
        """
        fr = self.fr
        if fr.node.size == 0:
            return False
        changed = False
        tiny = 1e-9 * force_scale
        if self._flips.size != fr.node.size:
            self._flips = np.zeros(fr.node.size, dtype=np.int64)
        if self._separated.size != fr.node.size:
            self._separated = np.zeros(fr.node.size, dtype=bool)
        # after pressing, a node that keeps re-sticking within one increment is left slipping (the
        # part springing back on the core rod chattered until the increment failed)
        chatter = t0 >= 1.0 - 1e-12
        N = -fr.side * f[fr.ndof]
        T = f[fr.tdof]
        nodes = fr.node
        ncomp = fr.ndof - 2 * nodes
        sel = np.ones(nodes.size, dtype=bool)
        slip = self._slip(x_n, x_1, t0, t1)
        elastic = self._elastic()       # stick or slip is the return mapping of follow_slip
        gap = fr.side * (x_1[nodes, ncomp] - self._normal_target(sel, t1))
        # above the die's (core rod's) top edge there is no wall: released for good
        if self._left.size != nodes.size:
            self._left = np.zeros(nodes.size, dtype=bool)
        # ... and a node released there at a converged iterate never comes back (the die's top corner
        # would pull it back down through friction, free it would rise again: it chattered)
        gone = ((fr.kind == "die") | (fr.kind == "core_rod")) & ((x_1[nodes, 1] > self.wall_top) | self._left)
        if contact:
            self._left |= gone
        for j in range(nodes.size):
            if gone[j]:
                if fr.active[j]:
                    fr.active[j] = False
                    changed = True
                continue
            if fr.can_separate[j]:
                if not fr.active[j]:
                    if contact and gap[j] > GAP_TOL:
                        fr.active[j] = True
                        # a tied node released in this increment that presses into the face again has
                        # no state of stick or separation (held, it pulls on the punch; free, it moves
                        # into it): it stays in contact sliding freely, a tie that has let go
                        fr.stick[j] = bool(np.isinf(fr.mu[j])) and not self._separated[j]
                        fr.s[j] = 0.0
                        changed = True
                    continue
                if contact and N[j] < -tiny:
                    fr.active[j] = False
                    self._separated[j] = True
                    changed = True
                    continue
            if elastic[j]:
                continue
            if not fr.stick[j] and fr.s[j] == 0.0:
                # frictionless start: the first slip sets the direction friction opposes
                if 0.0 < fr.mu[j] < np.inf and slip[j] != 0.0:     # (a tie that let go slides freely)
                    fr.s[j] = np.sign(slip[j])
                    changed = True
                continue
            if fr.stick[j]:
                if np.isinf(fr.mu[j]):      # tied: sticks while in contact
                    continue
                if abs(T[j]) > fr.mu[j] * max(N[j], 0.0) * (1.0 + STICK_TOL) + tiny:
                    fr.stick[j] = False
                    fr.s[j] = -np.sign(T[j])
                    changed = True
            elif fr.s[j] * slip[j] < 0.0:
                if chatter and self._flips[j] >= MAX_STICK_FLIPS:
                    continue        # chattering: it stays slipping for the rest of the increment
                fr.stick[j] = True
                self._flips[j] += 1
                changed = True
        return changed

    def reactions(self, f):
        """Punch forces (n_punch,) kN, whole 360 degree part, compressive positive."""
        out = np.zeros(len(self.punch_names))
        for k, name in enumerate(self.punch_names):
            idx = self.punch_nodes[name]
            fz = f[2 * idx + 1].sum()
            out[k] = (-fz if name.startswith("upper") else fz) / 1000.0
        return out

    # the axisymmetric constraints act on the global (r, z) dofs: the dof axes are the global ones
    @staticmethod
    def local_vector(v):
        """v (n_dof,) on the constraints' dof axes: here v itself."""
        return v

    global_vector = local_vector

    @staticmethod
    def local_matrix(indptr, indices, data):
        """The tangent's CSR data on the constraints' dof axes, in place: here unchanged."""

    def snapshot(self):
        """The active set at the start of an increment attempt (which starts its chatter count)."""
        fr = self.fr
        self._flips = np.zeros(fr.node.size, dtype=np.int64)
        self._separated = np.zeros(fr.node.size, dtype=bool)
        return fr.active.copy(), fr.stick.copy(), fr.s.copy(), fr.e_n.copy(), self._left.copy()

    def restore(self, snap):
        fr = self.fr
        fr.active[:], fr.stick[:], fr.s[:], fr.e_n[:], self._left = snap

    def commit(self):
        """The increment converged: the active set already is its end state; its last iterate's
        elastic slip becomes the committed one."""
        self.fr.e_n = self.fr.e_1.copy()
