"""Rigid tooling of a prismatic part: punch faces, vertical walls of any in-plane normal, mirror planes.

The constraints are exact (prescribed dofs and row operations), as in the
axisymmetric tooling (``solver.fe.contact``), whose rules carry over:

- a punch face node follows its punch in z; ``friction.punch: tied`` holds
  it in x and y too, a Coulomb mu lets it slip in the face's plane;
- a wall node (die outline, core-rod holes, the side of a neighbouring
  column's punch, mirror plane) cannot leave its wall.  The walls are
  vertical: straight (a line of the outline) or circular arcs.  A node on one
  wall is expressed in local axes (normal n out of the powder, tangent t =
  z x n, z), so the wall is one prescribed dof, its normal coordinate; a node on
  two walls of different normal (a corner) has x and y prescribed.  For an
  arc the local axes follow the node: they are set at the start of every
  increment from its position, and the target puts the node back on the arc,
  so a node sliding along a curved wall stays on it to second order in the
  increment's slide, without drift;
- friction on a wall is isotropic Coulomb in its tangent plane: a stuck node
  has its tangential dofs prescribed (a side face moves with its punch in z);
  a slipping one has the residual ``f_t + mu N s`` (N the contact force, s the
  unit slip direction in the tangent plane) as a row operation on the tangent,
  so Newton stays consistent; a stuck node whose tangential reaction exceeds
  mu N slips opposite to it, a slipping node whose slip reverses sticks, and
  a slipping node whose slip turns by more than ``SLIP_TURN`` takes the new
  direction (the active set changed).  A corner node slides along z with the
  friction of both walls (capacity mu_1 N_1 + mu_2 N_2);
- with ``friction.elastic_slip`` > 0 (the default, ABAQUS/Standard's elastic
  slip) a sticking node is not prescribed: it may slip elastically by e, and
  carries the friction force mu N e / gamma up to |e| = gamma (gamma the
  option's fraction of the contact elements' average length), beyond which it
  slips with mu N.  The stiffness mu N / gamma follows N (consistent tangent),
  and stick or slip is a return mapping at every iterate, not an active set:
  the exact stick chattered between neighbouring wall nodes at equilibrium
  (docs/solver-3d.md, the lug's softest corner);
- mirror planes are frictionless and never release.

What the axisymmetric tooling does and this one does not yet: release of a
wall where the contact force turns tensile (none does during pressing) and the
steps after pressing (unloading, ejection, the free part).

Forces are reported for the whole part, punch by punch (``reactions``): the
regions the mirror planes map onto each other press alike, so each punch gets
its share of its orbit's modelled force scaled to the orbit's whole area.
"""
from __future__ import annotations


import numpy as np

from ..fe.contact import node_average
from ..fe.friction import add_tangential_blocks, contact_length, elastic_slip_return, slip_state
from .assembly import rotate_blocks

#: a stuck node slips when its tangential reaction exceeds mu N by this relative amount
STICK_TOL = 1.0e-9
#: a slipping node whose slip direction turned by more than this (rad) takes the new direction
SLIP_TURN = 1.0e-3
#: normals closer than this (1 - cos) are the same wall direction
PARALLEL_TOL = 1.0e-9


class _Wall:
    """One vertical wall curve: a line ``n . x = offset`` or an arc about ``centre`` of ``radius``;
    ``sign`` = +1 where the normal out of the powder points away from the centre (the die), -1
    toward it (a core rod)."""

    def __init__(self, points, normals):
        n0 = normals[0]
        self.arc = bool(np.any(np.abs(normals - n0).max(axis=1) > 1e-9))
        if not self.arc:
            self.normal = n0 / np.linalg.norm(n0)
            self.offset = float(np.mean(points @ self.normal))
            return
        # the centre is where the normal lines meet (least squares)
        A = np.zeros((2, 2))
        b = np.zeros(2)
        for p, n in zip(points, normals):
            P = np.eye(2) - np.outer(n, n)
            A += P
            b += P @ p
        self.centre = np.linalg.solve(A, b)
        d = points - self.centre
        self.radius = float(np.mean(np.linalg.norm(d, axis=1)))
        self.sign = 1.0 if np.mean(np.einsum("ij,ij->i", d, normals)) > 0 else -1.0

    def plane(self, xy):
        """(normal (2,), offset) of the wall's tangent plane at the point nearest xy (k, 2)."""
        if not self.arc:
            return np.broadcast_to(self.normal, xy.shape).copy(), np.full(xy.shape[0], self.offset)
        d = xy - self.centre
        n = self.sign * d / np.linalg.norm(d, axis=1)[:, None]
        return n, n @ self.centre + self.sign * self.radius


class Tooling3D:
    """The constraints of one prismatic mesh and case (same methods as ``solver.fe.contact.Tooling``)."""

    #: (n_records,) int8 stick/slip state of each elastic-slip record at the last iterate
    #: (``solver.fe.friction.slip_state``); None with exact stick or before the first iterate
    slip_state = None

    def __init__(self, case, mesh):
        nodes = np.asarray(mesh.nodes, dtype=float)
        self.n_nodes = n = nodes.shape[0]
        self.case = case
        self.punch_names = list(case.punch_names)
        self.area_fraction = float(mesh.area_fraction)
        self._orbit_share = self._orbits(case.geometry)
        sets = {k: np.asarray(v, dtype=np.int64) for k, v in mesh.node_sets.items()}
        self._tied = isinstance(case.friction.punch, str)
        self.mu_punch = 0.0 if self._tied else float(case.friction.punch)
        owner = {}
        for name in self.punch_names:
            for i in sets.get("punch_" + name, ()):
                owner.setdefault(int(i), name)
        self.node_punch = owner
        self.punch_nodes = {name: np.array(sorted(i for i, p in owner.items() if p == name), dtype=np.int64)
                            for name in self.punch_names}
        # the wall curves, fitted to their nodes' fill positions and normals
        w = mesh.walls
        w_node = np.asarray(w.node, dtype=np.int64)
        w_kind = np.asarray(w.kind, dtype=object)
        w_curve = np.asarray(w.curve, dtype=np.int64)
        w_normal = np.asarray(w.normal, dtype=float)
        w_moves = np.asarray(w.moves_with, dtype=object)
        # one wall per curve and side: a region boundary is a side wall for the powder on either side
        # of it (different heights, opposite normals)
        keys = [(int(c), str(k), str(m)) for c, k, m in zip(w_curve, w_kind, w_moves)]
        self._walls = {}
        for key in sorted(set(keys)):
            sel = np.array([k == key for k in keys])
            self._walls[key] = _Wall(nodes[w_node[sel], :2], w_normal[sel])
        # per node: its walls (distinct directions), the first entry of each direction kept for friction
        by_node: dict[int, list] = {}
        for j in np.argsort(w_node, kind="stable"):
            i = int(w_node[j])
            lst = by_node.setdefault(i, [])
            if any(1.0 - abs(float(w_normal[j] @ e[3])) < PARALLEL_TOL and e[0] == keys[j] for e in lst):
                continue
            lst.append((keys[j], str(w_kind[j]), str(w_moves[j]), w_normal[j]))
        self._by_node = by_node
        one = sorted(i for i, lst in by_node.items() if self._directions(lst) == 1
                     and not (self._tied and i in owner))
        corner = sorted(i for i, lst in by_node.items() if self._directions(lst) >= 2
                        or (self._tied and i in owner))
        self._one = np.array(one, dtype=np.int64)              # local axes (n, t, z)
        self._one_wall = [by_node[i][0][0] for i in one]
        self._held = np.array(sorted(set(corner) | {i for i in owner if self._tied}), dtype=np.int64)
        self._build_friction(owner)
        self.gamma = case.friction.elastic_slip * contact_length(mesh, self.rec_node, _HEX_EDGES)
        self._axes_t0 = None
        self.T = np.tile(np.eye(3), (n, 1, 1))
        self.mask = np.zeros(n, dtype=bool)
        self.mask[self._one] = True
        self._nt = np.zeros((self._one.size, 2, 2))           # rows: n, t of each one-wall node
        self._one_offset = np.zeros(self._one.size)
        self._held_xy = np.zeros((self._held.size, 2))
        self._avg = node_average(mesh.elements, n)
        # what the driver reads for the axisymmetric steps after pressing
        self.retract, self.eject, self.free = {}, 0.0, False

    @staticmethod
    def _directions(lst):
        dirs = []
        for e in lst:
            if not any(1.0 - abs(float(e[3] @ d)) < PARALLEL_TOL for d in dirs):
                dirs.append(e[3])
        return len(dirs)

    def _build_friction(self, owner):
        """Friction records: node, its tangential local dofs, the (dof, kind, side) entries whose
        forces make the normal force N, and the wall that moves (side faces)."""
        recs = []
        one = set(self._one.tolist())
        for i, lst in sorted(self._by_node.items()):
            if i in owner:
                continue
            walls = [e for e in lst if e[1] != "mirror"]
            if not walls:
                continue
            if i in one:
                entries = [(3 * i, walls[0][1], 1.0, None)]
                tdofs = (3 * i + 1, 3 * i + 2)
            else:
                entries = []
                for _, kind, _, nrm in walls:
                    entries += [(3 * i, kind, 1.0, float(nrm[0])), (3 * i + 1, kind, 1.0, float(nrm[1]))]
                tdofs = (3 * i + 2,)
            moves = next((e[2] for e in walls if e[1] == "side"), "")
            recs.append((i, tdofs, entries, moves))
        if not self._tied:
            for i, name in sorted(owner.items()):
                side = 1.0 if name.startswith("upper") else -1.0
                if i not in self._by_node:
                    recs.append((i, (3 * i, 3 * i + 1), [(3 * i + 2, "punch", side, None)], ""))
                elif i in one:
                    recs.append((i, (3 * i + 1,), [(3 * i + 2, "punch", side, None)], ""))
        # padded arrays: up to 2 tangential dofs and E normal-force entries per record
        m = len(recs)
        E = max([len(r[2]) for r in recs], default=1)
        self.rec_node = np.array([r[0] for r in recs], dtype=np.int64)
        self.rec_t = np.full((m, 2), -1, dtype=np.int64)
        self.rec_d = np.zeros((m, E), dtype=np.int64)
        self.rec_kind = np.full((m, E), "", dtype=object)
        self.rec_scale = np.zeros((m, E))            # side x normal component: w = mu x scale
        for j, (i, tdofs, entries, _) in enumerate(recs):
            self.rec_t[j, :len(tdofs)] = tdofs
            self.rec_d[j] = 3 * i
            for k, (d, kind, side, comp) in enumerate(entries):
                self.rec_d[j, k], self.rec_kind[j, k] = d, kind
                self.rec_scale[j, k] = side * (1.0 if comp is None else comp)
        self.rec_moves = np.array([r[3] for r in recs], dtype=object)
        self.rec_w = np.zeros((m, E))
        self.stick = np.zeros(m, dtype=bool)
        self.s = np.zeros((m, 2))
        # elastic slip (local tangential axes) of the committed state and of the latest iterate
        self.e_n = np.zeros((m, 2))
        self.e_1 = np.zeros((m, 2))

    # ------------------------------------------------------------------
    def punch_z(self, name, t):
        """z (mm) of punch ``name`` at step time t (pressing: 0..1)."""
        return float(self.case.punch_z(name, min(t, 1.0)))

    def set_friction(self, density_el, rho_th):
        """mu of every friction entry at the start-of-increment relative density of its node's elements."""
        if not self.rec_node.size:
            return
        rel = np.broadcast_to(((self._avg @ density_el)[self.rec_node] / rho_th)[:, None], self.rec_kind.shape)
        mu = np.zeros(self.rec_kind.shape)
        for kind in ("die", "core_rod", "side"):
            sel = self.rec_kind == kind
            if sel.any():
                mu[sel] = self.case.friction.mu(kind, rel[sel])
        mu[self.rec_kind == "punch"] = self.mu_punch
        self.rec_w = mu * self.rec_scale

    def _set_axes(self, x_n):
        """Local axes of the one-wall nodes and the in-plane targets of the held nodes at x_n."""
        if self._one.size:
            n = np.empty((self._one.size, 2))
            off = np.empty(self._one.size)
            for key in sorted(set(self._one_wall)):
                sel = np.array([k == key for k in self._one_wall])
                n[sel], off[sel] = self._walls[key].plane(x_n[self._one[sel], :2])
            t = np.stack([-n[:, 1], n[:, 0]], axis=1)
            self._nt[:, 0], self._nt[:, 1] = n, t
            self._one_offset = off
            self.T[self._one, :2, :2] = self._nt
        for k, i in enumerate(self._held):
            lst = [e for e in self._by_node.get(int(i), ())]
            if not lst or (self._tied and int(i) in self.node_punch):
                self._held_xy[k] = x_n[i, :2]
                continue
            A, b = [], []
            for c, *_ in lst:
                nn, oo = self._walls[c].plane(x_n[i:i + 1, :2])
                A.append(nn[0])
                b.append(oo[0])
            self._held_xy[k] = np.linalg.lstsq(np.array(A), np.array(b), rcond=None)[0]

    def local_vector(self, v):
        """v (n_dof,) on the constraints' dof axes (one-wall nodes: n, t, z)."""
        if not self._one.size:
            return v
        out = v.copy()
        i = self._one
        vx, vy = v[3 * i], v[3 * i + 1]
        out[3 * i] = self._nt[:, 0, 0] * vx + self._nt[:, 0, 1] * vy
        out[3 * i + 1] = self._nt[:, 1, 0] * vx + self._nt[:, 1, 1] * vy
        return out

    def global_vector(self, v):
        """The inverse of :meth:`local_vector`."""
        if not self._one.size:
            return v
        out = v.copy()
        i = self._one
        vn, vt = v[3 * i], v[3 * i + 1]
        out[3 * i] = self._nt[:, 0, 0] * vn + self._nt[:, 1, 0] * vt
        out[3 * i + 1] = self._nt[:, 0, 1] * vn + self._nt[:, 1, 1] * vt
        return out

    def local_matrix(self, indptr, indices, data):
        """The tangent's CSR data on the constraints' dof axes, in place (T K T^T)."""
        if self._one.size:
            rotate_blocks(indptr, indices, data, self.T, self.mask)

    def _wall_dz(self, t0, t1):
        """z travel (m,) mm of each record's wall over the increment (side faces move with their punch)."""
        out = np.zeros(self.rec_node.size)
        for name in set(self.rec_moves.tolist()) - {""}:
            out[self.rec_moves == name] = self.punch_z(name, t1) - self.punch_z(name, t0)
        return out

    def _tangential(self, X, dz=None):
        """Values (m, 2) of X (n_dof,) at the records' tangential dofs (0 at padding), less ``dz`` on z."""
        valid = self.rec_t >= 0
        out = np.where(valid, X[np.where(valid, self.rec_t, 0)], 0.0)
        if dz is not None:
            out -= np.where(valid & (self.rec_t % 3 == 2), dz[:, None], 0.0)
        return out

    def targets(self, t0, t1, x_n):
        """Prescribed local dofs and their end-of-increment values (local coordinates, mm)."""
        if self._axes_t0 != t0:        # axes fixed within an increment (and its cutback retries)
            self._set_axes(x_n)
            self._axes_t0 = t0
        dofs, vals = [], []
        for name, idx in self.punch_nodes.items():
            if idx.size:
                dofs.append(3 * idx + 2)
                vals.append(np.full(idx.size, self.punch_z(name, t1)))
        if self._one.size:
            dofs.append(3 * self._one)
            vals.append(self._one_offset.copy())
        if self._held.size:
            dofs += [3 * self._held, 3 * self._held + 1]
            vals += [self._held_xy[:, 0].copy(), self._held_xy[:, 1].copy()]
        if self.stick.any():
            X_n = self.local_vector(x_n.ravel())
            target = self._tangential(X_n, -self._wall_dz(t0, t1))
            keep = self.stick[:, None] & (self.rec_t >= 0)
            dofs.append(self.rec_t[keep])
            vals.append(target[keep])
        if not dofs:
            return np.zeros(0, np.int64), np.zeros(0)
        return np.concatenate(dofs).astype(np.int64), np.concatenate(vals)

    def follow_slip(self, f, x_n, x_1, t0, t1, indptr, indices, data):
        """Turn each slipping node's friction direction s to its slip at the iterate x_1 and add the
        derivative of that direction to the tangent (local axes, in place): the residual
        ``f_t - P s`` (P = sum w f_n = -mu N) gains ``-P (I - s s^T) / |slip|`` on the node's
        tangential dofs.  A wall's tangent plane is two-dimensional, so the slip direction is an
        unknown of the Newton, not a fixed active-set choice: re-set only after convergence, the
        direction chased the slip without converging where the powder is soft in shear (the lug at
        R = 1.5, alpha = 0.22 turned ~100 nodes by 0.1..15 degrees per re-solve until the increment
        failed).  A slip that reverses (s . slip <= 0) keeps s, so the active set makes it stick."""
        if not self.rec_node.size:
            return
        slip = self._slip(x_n, x_1, t0, t1)
        if self.gamma > 0.0:
            self._elastic_slip(f, slip, indptr, indices, data)
            return
        sn = np.sqrt((slip * slip).sum(axis=1))
        turn = ~self.stick & ((slip * self.s).sum(axis=1) > 0.0)
        if not turn.any():
            return
        s = slip[turn] / sn[turn, None]
        self.s[turn] = s
        F = self.local_vector(f)
        P = (self.rec_w[turn] * F[self.rec_d[turn]]).sum(axis=1)
        block = -(P / sn[turn])[:, None, None] * (np.eye(2)[None] - s[:, :, None] * s[:, None, :])
        add_tangential_blocks(self.rec_t[turn], block, indptr, indices, data)

    def _slip(self, x_n, x_1, t0, t1):
        """Slip (m, 2) of each record over the increment to the iterate x_1, local tangential axes,
        relative to its wall (side faces move with their punch)."""
        return self._tangential(self.local_vector(x_1.ravel())) - self._tangential(
            self.local_vector(x_n.ravel()), self._wall_dz(t0, t1))

    def _elastic_slip(self, f, slip, indptr, indices, data):
        """Elastic-slip Coulomb friction at the iterate (``solver.fe.friction``): the return mapping
        of the trial elastic slip e = e_n + slip onto |e| <= gamma sets q (|q| <= 1; ``slip_rows``
        makes the residual ``f_t - P q``, P = sum w f_n = -mu N), and the tangent gains
        ``-P dq/dslip``: I / gamma sticking, (I - q q^T) / |e| slipping."""
        F = self.local_vector(f)
        P = (self.rec_w * F[self.rec_d]).sum(axis=1)
        q, on, block = elastic_slip_return(self.e_n + slip, P, self.gamma)
        self.s = q
        self.e_1 = self.gamma * q
        self.slip_state = slip_state(q, on)
        add_tangential_blocks(self.rec_t[on], block[on], indptr, indices, data)

    def slip_rows(self):
        """(t_rows, n_rows, coef) of the slipping nodes for ``solver.fe.contact.constrain``."""
        sl = ~self.stick
        sel = (sl[:, None, None] & (self.s[:, :, None] != 0.0) & (self.rec_t[:, :, None] >= 0)
               & (self.rec_w[:, None, :] != 0.0))
        j, a, e = np.nonzero(sel)
        return self.rec_t[j, a], self.rec_d[j, e], self.s[j, a] * self.rec_w[j, e]

    def update_active_set(self, f, x_n, x_1, t0, t1, force_scale, contact=True):
        """Stick/slip switches and slip-direction turns; True if anything changed (walls do not
        release during pressing, so ``contact`` has nothing to switch)."""
        if not self.rec_node.size or self.gamma > 0.0:
            return False        # elastic slip: stick or slip follows each iterate (follow_slip)
        tiny = 1e-9 * force_scale
        F = self.local_vector(f)
        slip = self._slip(x_n, x_1, t0, t1)
        T = self._tangential(F)
        active = (self.rec_w != 0.0).any(axis=1)
        cap = np.maximum(-(self.rec_w * F[self.rec_d]).sum(axis=1), 0.0)
        tn = np.sqrt((T * T).sum(axis=1))
        sn = np.sqrt((slip * slip).sum(axis=1))
        dot = (slip * self.s).sum(axis=1)
        unset = ~self.s.any(axis=1)
        # a stuck node whose reaction exceeds mu N slips, opposite to the reaction
        go = active & self.stick & (tn > cap * (1.0 + STICK_TOL) + tiny)
        # frictionless start: the first slip sets the direction
        first = active & ~self.stick & unset & (sn > 0.0)
        # a slip that reverses sticks; one that turns takes the new direction
        back = active & ~self.stick & ~unset & (dot < 0.0)
        cosang = np.clip(dot / np.where(sn > 0.0, sn, 1.0), -1.0, 1.0)
        turn = active & ~self.stick & ~unset & ~back & (sn > 0.0) & (np.arccos(cosang) > SLIP_TURN)
        self.s[go] = -T[go] / tn[go, None]
        self.s[first | turn] = slip[first | turn] / sn[first | turn, None]
        self.stick[go] = False
        self.stick[back] = True
        return bool(go.any() or first.any() or back.any() or turn.any())

    def reactions(self, f):
        """Punch forces (n_punch,) kN, compressive positive, each punch's own in the whole part: the
        regions a mirror plane maps onto each other press alike, so a punch's force is its orbit's
        modelled force scaled to the orbit's whole area, shared equally (a punch the mirror planes
        leave out of the model gets its image's)."""
        modelled = np.zeros(len(self.punch_names))
        for k, name in enumerate(self.punch_names):
            fz = f[3 * self.punch_nodes[name] + 2].sum()
            modelled[k] = (-fz if name.startswith("upper") else fz) / 1000.0
        return self._orbit_share @ modelled

    def _orbits(self, geometry):
        """(n_punch, n_punch) matrix: whole-part punch forces from the modelled ones."""
        n = geometry.n_regions
        images = [tuple(range(n))] + [tuple(im) for im in geometry.region_images]
        orbit = [{k} for k in range(n)]
        for k in range(n):
            todo = [k]
            while todo:
                j = todo.pop()
                for im in images:
                    if im[j] not in orbit[k]:
                        orbit[k].add(im[j])
                        todo.append(im[j])
        full = np.array([_full_area(geometry, k) for k in range(n)])
        kept = geometry.region_areas()
        names = self.punch_names
        share = np.zeros((len(names), len(names)))
        for a, na in enumerate(names):
            side, k = na.split("_")
            o = sorted(orbit[int(k)])
            scale = full[o].sum() / kept[o].sum() / len(o)
            for j in o:
                share[a, names.index(f"{side}_{j}")] = scale
        return share

    def snapshot(self):
        return self.stick.copy(), self.s.copy()

    def commit(self):
        """The increment converged: its last iterate's elastic slip becomes the committed one."""
        self.e_n = self.e_1.copy()

    def restore(self, snap):
        self.stick[:], self.s[:] = snap


#: the 12 edges of a hexahedron in VTK_HEXAHEDRON order (0-3 bottom, 4-7 top)
_HEX_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))


def _full_area(geometry, k):
    """Area (mm2) of region k in the whole part: its loop less the loops cut out of it."""
    loops = {"hole": geometry.holes, "region": geometry.regions}
    return geometry.regions[k].area - sum(loops[kind][i].area for kind, i in geometry.region_inner[k])
