"""``solve(case, mesh, progress=None) -> Solution``: quasi-static pressing by Newton-Raphson.

Per increment (step time t0 -> t1, pressing is 0 -> 1):

- predictor: the previous increment's displacement, scaled by the step ratio;
- Newton-Raphson on the full (non-symmetric) consistent tangent of
  assembly.py with the tooling's constraints as row operations (contact.py),
  solved by the discretisation's linear solver (linear.py: SciPy's SuperLU with
  its ``permc_spec`` for the axisymmetric one, PARDISO or SuperLU in SymmetricMode
  for the 3-D one; docs/linear-solver.md);
- backtracking line search: a correction that raises the largest free
  residual is halved (at most ``LINE_SEARCH_MAX`` times); after pressing only one
  that raises it more than ``LINE_SEARCH_RISE``-fold (the die exit's and the
  unloading's corrections raise the largest residual a little on the way to
  quadratic convergence; on the ring, halving them cost iterations);
- convergence (ABAQUS/Standard's criteria): largest free residual <=
  ``tolerances.force`` x mean nodal force magnitude, and largest displacement
  correction <= ``tolerances.displacement`` x largest displacement increment
  (or a residual below 1e-8 of the force scale); then the contact active set
  is updated and, if it changed, the iterations go on;
- automatic incrementation: a failed attempt (no convergence in
  ``max_newton`` iterations plus one per contact-set change and one per
  iteration that changed an elastic-slip node's stick/slip state, a material
  point not converged or at theoretical density, NaN, an element whose
  jacobian ratio falls below ``JACOBIAN_RATIO_MIN``) is retried with
  ``dt * CUTBACK``; after two consecutive increments converging in at most
  ``EASY_ITERATIONS`` iterations (not counting contact-set changes) dt grows
  by ``GROWTH`` (capped by ``maximum``); increments end on the motion tables'
  breakpoints.

A run that cannot go on (failure at the minimum increment, too many
increments, wall-clock limit, any unexpected error) returns a Solution with
``status='failed'``, a message saying what to change, and the fields of the
last converged increment; ``solve`` never raises.

Process steps (``case.steps``), in step time:

- pressing, 0 -> 1: the case's punch motions;
- unloading, 1 -> 2: the upper punches retract by ``UNLOAD_TRAVEL`` of their
  column's final height; the powder springs back inside the die, separating
  from them; the lower punches stay.  Once no upper punch touches the part the
  rest of the retraction is taken in one increment;
- ejection, 2 -> 3: every punch rises by the same travel, until the lowest
  lower punch face is ``case.EJECT_CLEARANCE`` of the part's height above the die's
  top edge (``case.die_top``); wall nodes above that edge are released (the
  part springs back as it leaves the die), die and core-rod friction act while
  in contact; then 3 -> 4, the free part: the lower punch faces become
  frictionless supports and the part relaxes, in one increment (no punch moves).

Each step has its own increment sizes (``case.increments.of_step``; after
pressing a step starts at its largest).  After pressing the predictor
extrapolates only an increment whose contact/friction set did not change; an
ejection increment that is not extrapolated starts from the part raised with the
punches (they all rise by the same travel), and its contact set follows from that
first iterate on, so that the wall nodes passing the die's top edge are released
before the first correction.

Results refer to the configuration at the end of the last step; ``steps``
keeps a snapshot at the end of each (pressed, unloaded, ejected), and
``crack_time`` / ``crack_surface`` record, per element, when (step time) and on
which surface (shear, transition, corner, apex) its stress first reached a
failure surface after pressing: where green parts crack.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..material import pack, pressure_and_mises
from .case import STEP_STATE
from .contact import constrain
from .linear import LinearSolverError, linear_solver

CUTBACK = 0.25
GROWTH = 1.5
EASY_ITERATIONS = 4
LINE_SEARCH_MAX = 4
#: after pressing, a full correction is halved only if it raises the largest free residual more than this
LINE_SEARCH_RISE = 4.0
MAX_SET_CHANGES = 25
#: Newton iterations during which the contact set is updated every iteration
ACTIVE_SET_ITERATIONS = 5
#: displacements below this fraction of the element size count as no motion (convergence criterion)
STILL = 1.0e-6
#: an element whose det J at a Gauss point falls below this fraction of its fill value fails the increment
JACOBIAN_RATIO_MIN = 0.02
#: unloading: each upper punch retracts by this fraction of its column's final height (3 % is
#: several times the elastic spring-back of iron powder compacts, ~ sigma/E ~ 0.5 %)
UNLOAD_TRAVEL = 0.03
#: the surfaces a stress state reaches when a green compact would crack (not elastic, not the cap)
CRACK_SURFACES = (1, 3, 4, 5)
#: step time at the end of each step (the ejection's includes the free part)
STEP_ENDS = {"pressing": 1.0, "unloading": 2.0, "ejection": 4.0}


@dataclass
class Solution:
    """Result of one run; per-element arrays (n_el,) refer to the final configuration.

    nodes_final (n_nodes, 2) mm [r, z]; density, density_pl g/cm3; ev_pl,
    eq_plastic_strain (-); p, q, pb MPa; surface int8; jacobian_ratio (-);
    stress (n_el, 4) MPa [r, z, theta, rz], tension positive.  History
    (n_inc,) / (n_inc, n_punch): time (step fraction), punch_displacement (mm,
    travel into the powder, positive), punch_force (kN, 360 degrees,
    compressive positive).  timings: seconds in assembly (kinematics and
    element loops), return_mapping, contact, linear_solve.  steps: one dict per
    finished step (name 'pressed' / 'unloaded' / 'ejected', time, nodes (n_nodes, 2),
    density (n_el,), stress (n_el, 4), ev_pl (n_el,)); crack_time (n_el,) step time
    (NaN: never), crack_surface (n_el,) int8 (0: never), see the module docstring.  energy:
    'internal', the work of the internal forces summed over the increments (N mm, the modelled part;
    ABAQUS's ALLIE), and 'hourglass', its share done by the hourglass forces (ALLAE; NaN where the
    discretisation does not compute it).
    """

    nodes_final: np.ndarray
    density: np.ndarray
    density_pl: np.ndarray
    ev_pl: np.ndarray
    eq_plastic_strain: np.ndarray
    p: np.ndarray
    q: np.ndarray
    pb: np.ndarray
    surface: np.ndarray
    jacobian_ratio: np.ndarray
    stress: np.ndarray
    time: np.ndarray
    punch_displacement: np.ndarray
    punch_force: np.ndarray
    punch_names: list
    status: str
    message: str
    n_increments: int
    n_newton_iterations: int
    wall_time_s: float
    timings: dict = field(default_factory=dict)
    linear_stats: dict = field(default_factory=dict)   # the linear solver's counts (PARDISO: factorisations, GMRES solves)
    steps: list = field(default_factory=list)
    crack_time: np.ndarray | None = None
    crack_surface: np.ndarray | None = None
    ejection_travel: float = 0.0
    energy: dict = field(default_factory=dict)


class _IncrementFailed(Exception):
    """An attempt that must be cut back; the message says why."""


class _RunFailed(Exception):
    """The run cannot go on; the message is for the user."""


def _no_convergence(iterations, max_newton, set_changes, converged_changes, rnorm, slip_changes=0) -> str:
    """The reason of an increment whose Newton budget (max_newton plus one per contact/friction set
    change and one per iteration that changed an elastic-slip node's stick/slip state) ran out; it
    says when the budget went on set changes at converged iterates, where the equilibrium was found
    each time and the contact, not Newton, did not settle."""
    msg = f"Newton did not converge in {iterations} iterations (residual {rnorm:.2e} of the force scale"
    extra = [f"one per {what}, of which there were {n}" for what, n in (
        ("contact/friction set change", set_changes),
        ("iteration that changed the stick/slip state of an elastic-slip node", slip_changes)) if n]
    if extra:
        msg += f"; the budget was max_newton {max_newton} plus " + " plus ".join(extra)
    msg += ")"
    if converged_changes:
        msg += (f": {converged_changes} time(s) the iterate converged and the contact/friction set then "
                "changed, so the set did not settle rather than the equilibrium")
    return msg


def solve(case, mesh, progress=None, point_update=None) -> Solution:
    """Press ``case`` on ``mesh``; never raises (failures are recorded in the Solution).

    progress: optional callable receiving a dict per converged increment with
    keys increment, time_fraction, dt, newton_iterations, residual (largest
    free residual over the force scale).  point_update: the material point
    function (default :func:`solver.material.update`; :func:`solver.fe.elastic.update`
    for elastic checks).
    """
    t_wall = _time.perf_counter()
    run = None
    try:
        run = _Run(case, mesh, progress, point_update, t_wall)
        run.press()
        done = ("pressing", "pressing and unloading", "pressing, unloading and ejection")[len(case.steps) - 1]
        done += " completed"
        return run.solution("converged", done)
    except _RunFailed as exc:
        return run.solution("failed", str(exc))
    except Exception as exc:  # a recorded failure, never a traceback
        msg = f"internal error ({type(exc).__name__}: {exc}); please report it with the case file"
        if run is None or run.x_n is None:
            return _empty_solution(case, mesh, msg, _time.perf_counter() - t_wall)
        return run.solution("failed", msg)


def discretise(case, mesh, timings):
    """The discretisation and tooling of ``mesh``: axisymmetric Q4 (solver.fe) or, for a mesh of a
    prismatic part, 3-D hexahedra (solver.fe3d)."""
    if np.asarray(mesh.nodes).shape[1] == 3:
        from ..fe3d.discretisation import Prismatic
        from ..fe3d.contact import Tooling3D
        return Prismatic(mesh, timings), Tooling3D(case, mesh)
    from .contact import Tooling
    from .discretisation import Axisymmetric
    return Axisymmetric(mesh, timings), Tooling(case, mesh)


def _empty_solution(case, mesh, msg, wall):
    n_el = len(mesh.elements)
    n_stress = 6 if np.asarray(mesh.nodes).shape[1] == 3 else 4
    nan = np.full(n_el, np.nan)
    names = list(case.punch_names)
    return Solution(np.asarray(mesh.nodes, float).copy(), nan, nan, nan, nan, nan, nan, nan,
                    np.zeros(n_el, np.int8), nan, np.full((n_el, n_stress), np.nan), np.zeros(0),
                    np.zeros((0, len(names))), np.zeros((0, len(names))), names, "failed", msg, 0, 0, wall,
                    {"assembly": 0.0, "return_mapping": 0.0, "contact": 0.0, "linear_solve": 0.0})


class _Run:
    def __init__(self, case, mesh, progress, point_update, t_wall):
        self.x_n = None
        if point_update is None:
            from ..material import update as point_update
        self.update = point_update
        self.case, self.progress, self.t_wall = case, progress, t_wall
        self.card = case.material
        self.arrays = pack(self.card)
        self.timings = {"assembly": 0.0, "return_mapping": 0.0, "contact": 0.0, "linear_solve": 0.0}
        self.disc, self.tooling = discretise(case, mesh, self.timings)
        disc = self.disc
        self.linear = linear_solver(disc)
        self.elements = disc.elements
        self.x_fill = disc.x_fill
        n_el = self.elements.shape[0]
        self.n_dof = disc.n_dof
        self.indptr, self.indices, self.diag = disc.indptr, disc.indices, disc.diag
        self.V0 = disc.V0
        # committed state
        self.x_n = self.x_fill.copy()
        self.x_prev_step = np.zeros_like(self.x_n)
        self.stress_n = np.zeros((n_el, 6))
        self.ev_pl_n = np.full(n_el, self.card.ev_pl0)
        self.eps_pl_n = np.zeros((n_el, 6))
        self.density_n = np.full(n_el, self.card.fill_density)
        self.Q_n = np.zeros(disc.hourglass_shape)
        self.surface_n = np.zeros(n_el, np.int8)
        self.steps = []
        self.crack_time = np.full(n_el, np.nan)
        self.crack_surface = np.zeros(n_el, np.int8)
        self.f_n = np.zeros(self.n_dof)
        # work of the internal forces, 1/2 (f_n + f_1) . du per increment, and its hourglass share (N mm)
        self.energy = {"internal": 0.0, "hourglass": 0.0}
        self.force_sum = 0.0        # sum over converged increments of their force scale, N
        self.set_changes = 0        # contact/friction set changes of the last converged increment
        self.fscale = 0.0
        self.t = 0.0
        self.hist_t, self.hist_d, self.hist_f = [], [], []
        self.n_inc = 0
        self.n_newton = 0
        self.f = disc.f
        self.data = disc.data

    # ------------------------------------------------------------------
    def evaluate(self, x1, with_matrix=True):
        """Internal force (and tangent) at trial coordinates x1; returns the PointUpdate."""
        return self.disc.evaluate(self.x_n, x1, self.stress_n, self.eps_pl_n, self.ev_pl_n, self.density_n,
                                  self.Q_n, self.E_n, self.nu_n,
                                  lambda *a: self.update(self.arrays, *a), with_matrix)

    def press(self):
        case, inc = self.case, self.case.increments
        from .elastic import young_poisson_many

        t_end = STEP_ENDS[case.steps[-1]]
        breaks = sorted({0.0, *[b for b in (1.0, 2.0, 3.0, 4.0) if b <= t_end],
                         *[b for c in case.columns for b in c.breakpoints()]})
        lim = inc.of_step("pressing")
        dt = min(lim.initial, lim.maximum)
        easy = 0
        dt_prev = None
        tol = inc.tolerances
        while self.t < t_end - 1e-12:
            if self.begin_step():
                dt_prev = None          # a new step: the predictor restarts from rest
                lim = inc.of_step(self.step)
                # the free part moves no punch: its whole load is the release of the supports' reactions
                # at its start, taken in one increment.  Where the release is plastic the answer depends on
                # that path: ramping the reactions to zero instead moved the ring's mean ejected density by
                # about 20 % of its change (0.49 mm mesh, -0.172 against -0.145 g/cm3)
                dt = 1.0 if self.tooling.free else min(lim.initial, lim.maximum)
            if self.n_inc >= inc.max_increments:
                raise _RunFailed(f"maximum number of increments ({inc.max_increments}) reached at step time "
                                 f"{self.t:.4g}; raise increments.max_increments or increments.minimum")
            if case.time_limit_s is not None and _time.perf_counter() - self.t_wall > case.time_limit_s:
                raise _RunFailed(f"wall-clock limit of {case.time_limit_s:g} s reached at step time "
                                 f"{self.t:.4g}; raise time_limit_s or coarsen the mesh")
            nxt = min(b for b in breaks if b > self.t + 1e-12)
            t1 = min(self.t + dt, nxt)
            if nxt - t1 < 1e-9:
                t1 = nxt
            self.E_n, self.nu_n = young_poisson_many(*self.arrays[:4], self.density_n)
            self.tooling.set_friction(self.density_n, self.card.theoretical_density)
            snap = self.tooling.snapshot()
            try:
                # after pressing, the last increment is extrapolated only if its contact/friction set did
                # not change: one that released wall nodes (spring-back, the die's top edge) moved them
                # once, and repeating that overshoots (ring, 0.49 mm, unloading + ejection + free part:
                # 560 Newton iterations always extrapolating, 238 never, 233 so; over it and four
                # corners of the search box 1828, 1477 and 1364)
                one_off = self.step != "pressing" and self.set_changes > 0
                scale = 0.0 if dt_prev is None or one_off else (t1 - self.t) / dt_prev
                # the ejection from rest: the part rides up on the punches (ring, 0.245 mm: 21 increments / 112
                # Newton iterations instead of 389 / 1758 when the step starts at its largest increment)
                rise = 0.0
                if scale == 0.0 and self.tooling.eject and not self.tooling.free:
                    name = case.punch_names[0]
                    rise = self.tooling.punch_z(name, t1) - self.tooling.punch_z(name, self.t)
                iters, resid, res, x1 = self.increment(self.t, t1, scale, tol, inc.max_newton, rise)
            except _IncrementFailed as exc:
                self.tooling.restore(snap)
                dt = (t1 - self.t) * CUTBACK
                easy = 0
                if dt < lim.minimum * (1 - 1e-9):
                    rho_pl = self.card.fill_density * np.exp(self.ev_pl_n.max() - self.card.ev_pl0)
                    raise _RunFailed(f"no convergence at the minimum increment ({lim.minimum:g}) at step time "
                                     f"{self.t:.4g}: {exc}; highest plastic density {rho_pl:.4g} g/cm3 "
                                     f"(theoretical density {self.card.theoretical_density:g})")
                continue
            self.commit(t1, x1, res)
            dt_prev = t1 - self.t_prev
            # like ABAQUS, contact changes (severe discontinuity iterations) do not count against growth
            easy = easy + 1 if iters - self.set_changes <= EASY_ITERATIONS else 0
            if easy >= 2:
                dt = min(dt_prev * GROWTH, lim.maximum)
                easy = 0
            else:
                dt = min(max(dt, dt_prev), lim.maximum)
            if "unloading" in case.steps and self.step == "unloading" and self.tooling.retracted_clear():
                # the upper punches have left the part: the rest of their retraction changes nothing
                dt = 2.0 - self.t
            if self.progress is not None:
                self.progress({"increment": self.n_inc, "time_fraction": self.t, "dt": dt_prev,
                               "newton_iterations": iters, "residual": resid})

    @property
    def step(self) -> str:
        """The step the step time is in: pressing (0 -> 1), unloading (1 -> 2), ejection (2 -> 4)."""
        return "pressing" if self.t < 1.0 - 1e-12 else "unloading" if self.t < 2.0 - 1e-12 else "ejection"

    def begin_step(self) -> bool:
        """Start the step the step time has reached (unloading at 1, ejection at 2, the free part
        at 3); True if one started."""
        case, tool, t = self.case, self.tooling, self.t
        if "unloading" in case.steps and t >= 1.0 - 1e-12 and not tool.retract:
            tool.begin_unloading({f"upper_{k}": UNLOAD_TRAVEL * (c.final_hi - c.final_lo)
                                  for k, c in enumerate(case.columns)})
            return True
        if "ejection" in case.steps and t >= 2.0 - 1e-12 and not tool.eject:
            tool.begin_ejection(case.ejection_travel, case.die_top)
            return True
        if "ejection" in case.steps and t >= 3.0 - 1e-12 and not tool.free:
            tool.begin_free()
            return True
        return False

    def increment(self, t0, t1, scale, tol, max_newton, rise=0.0):
        """One increment t0 -> t1 from the predictor x_n + scale * (last increment's displacement), every
        node raised by ``rise`` (mm); returns (Newton iterations, residual, PointUpdate, x1)."""
        tool = self.tooling
        x1 = self.x_n + scale * self.x_prev_step
        if rise:
            x1[:, -1] += rise
        x_prev = du_prev = None
        r_prev = math.inf
        fixed_prev = math.inf
        step = 1.0
        n_iter = 0
        set_changes = 0
        converged_changes = 0   # set changes made at an iterate that had converged
        # iterations that changed the stick/slip state of an elastic-slip node: severe discontinuities
        # as for ABAQUS/Standard, outside the budget (up to MAX_SET_CHANGES).  The first increments
        # from the stress-free fill need them: rate-independent plasticity and Coulomb friction are
        # both positively homogeneous in the increment, so a cutback does not make those increments
        # easier (the ring at R 1.5, mu 0.35: 40 iterations at dt 0.01, 21 at 0.0025, then 11, 6, 5, 4)
        slip_changes = 0
        slip_ref = None
        ls = 0
        reuse = False
        while True:
            if self.case.time_limit_s is not None and _time.perf_counter() - self.t_wall > self.case.time_limit_s:
                raise _RunFailed(f"wall-clock limit of {self.case.time_limit_s:g} s reached at step time "
                                 f"{t0:.4g}; raise time_limit_s or coarsen the mesh")
            if reuse:
                reuse = False       # same iterate, new contact set: only the constraints change
            else:
                res = self.evaluate(x1, True)
                self.n_newton += 1
                n_iter += 1
            bad = np.flatnonzero(res.status != 0)
            if bad.size:
                e = bad[0]
                why = {1: "return mapping did not converge", 2: "theoretical density reached",
                       3: "invalid (NaN) strain"}.get(int(res.status[e]), "material failure")
                # past the first iterate the state is a Newton trial, not the committed one: a
                # diverging Newton reports "theoretical density" where the part is far from it
                when = f" at Newton iterate {n_iter} (a trial state)" if n_iter > 1 else ""
                raise _IncrementFailed(f"{why}{when} in {bad.size} element(s), first {e} at "
                                       f"{self.disc.where(e, self.x_n)}")
            tc = _time.perf_counter()
            f = self.f
            fscale = max(np.abs(f).sum() / max(np.count_nonzero(f), 1), 1e-30)
            if t0 >= 1.0 - 1e-12:
                # after pressing the forces die away (a free part carries none): like ABAQUS, judge the
                # residual against the force averaged over the history, not against round-off
                fscale = max(fscale, self.force_sum / max(self.n_inc, 1))
            self.fscale = fscale
            # early iterations: let the stick/slip and contact set follow the iterate (a
            # stuck wall would otherwise pin the powder while the punch moves)
            # (from the first iterate where the predictor moved the part: the ejection's rise)
            if (1 if rise else 2) <= n_iter <= ACTIVE_SET_ITERATIONS and set_changes < MAX_SET_CHANGES:
                if tool.update_active_set(f, self.x_n, x1, t0, t1, fscale, contact=False):
                    set_changes += 1
                    r_prev, du_prev = math.inf, None
            dofs, vals = tool.targets(t0, t1, self.x_n)
            # the constraints act on the tooling's dof axes (3-D walls: normal, tangent, z)
            f_c = tool.local_vector(f)
            x_c = tool.local_vector(x1.ravel())
            R = f_c.copy()
            data = self.data.copy()
            tool.local_matrix(self.indptr, self.indices, data)
            tool.follow_slip(f, self.x_n, x1, t0, t1, self.indptr, self.indices, data)
            t_rows, n_rows, coef = tool.slip_rows()
            constrain(self.indptr, data, self.diag, R, f_c, t_rows, n_rows, coef, dofs,
                      vals - x_c[dofs])
            free = np.ones(self.n_dof, dtype=bool)
            free[dofs] = False
            rnorm = np.abs(R[free]).max() / fscale if free.any() else 0.0
            fixed_err = np.abs(vals - x_c[dofs]).max() if dofs.size else 0.0
            self.timings["contact"] += _time.perf_counter() - tc
            if not math.isfinite(rnorm):
                raise _IncrementFailed("residual is not finite (NaN)")
            # backtracking line search on the free residual
            # (only for corrections that moved no prescribed dof: those residuals do not compare)
            rise_ok = LINE_SEARCH_RISE if t0 >= 1.0 - 1e-12 and ls == 0 else 1.0
            if du_prev is not None and fixed_prev == 0.0 and rnorm > rise_ok * r_prev and ls < LINE_SEARCH_MAX:
                step *= 0.5
                ls += 1
                x1 = x_prev + step * du_prev
                self.n_newton -= 1
                n_iter -= 1
                continue
            ls = 0
            state = tool.slip_state
            if state is not None:
                if slip_ref is not None and not np.array_equal(state, slip_ref):
                    slip_changes = min(slip_changes + 1, MAX_SET_CHANGES)
                slip_ref = state
            # an increment in which nothing moves (a part at rest after unloading) judges its corrections
            # against a millionth of the element size, not against a motion of round-off size
            incr = max(np.abs(x1 - self.x_n).max(), STILL * self.case.mesh.size)
            du_ok = du_prev is not None and np.abs(step * du_prev).max() <= tol.displacement * incr
            if fixed_err <= 1e-12 * max(incr, 1.0) and ((rnorm <= tol.force and du_ok) or rnorm <= 1e-8):
                tc = _time.perf_counter()
                changed = tool.update_active_set(f, self.x_n, x1, t0, t1, fscale)
                self.timings["contact"] += _time.perf_counter() - tc
                if not changed:
                    self.check_distortion(x1)
                    self.set_changes = set_changes
                    return n_iter, rnorm, res, x1
                set_changes += 1
                converged_changes += 1
                if set_changes > MAX_SET_CHANGES:
                    raise _IncrementFailed("contact/friction active set does not settle")
                r_prev = math.inf
                du_prev = None
                reuse = True
                continue
            if n_iter > max_newton + set_changes + slip_changes:
                raise _IncrementFailed(_no_convergence(n_iter - 1, max_newton, set_changes, converged_changes, rnorm,
                                                       slip_changes))
            tl = _time.perf_counter()
            try:
                self.linear.factor(self.indptr, self.indices, data, self.n_dof)
                du = self.linear.solve(-R)
            except LinearSolverError as exc:
                raise _IncrementFailed(f"singular tangent ({exc})") from None
            self.timings["linear_solve"] += _time.perf_counter() - tl
            if not np.all(np.isfinite(du)):
                raise _IncrementFailed("linear solve returned NaN")
            du = tool.global_vector(du)
            x_prev, du_prev, r_prev, step = x1, du.reshape(-1, self.disc.dim), rnorm, 1.0
            fixed_prev = 0.0 if fixed_err <= 1e-12 * max(incr, 1.0) else fixed_err
            x1 = x1 + du_prev

    def check_distortion(self, x1):
        ratio = self.disc.jacobian_ratio(x1)
        worst = int(np.argmin(ratio))
        if not ratio[worst] >= JACOBIAN_RATIO_MIN:
            raise _IncrementFailed(f"element {worst} at {self.disc.where(worst, x1)} is distorted "
                                   f"(jacobian ratio {ratio[worst]:.3g} < {JACOBIAN_RATIO_MIN}); refine or "
                                   f"grade the mesh toward the punch/die corners")
        self.jac_ratio_trial = ratio

    def commit(self, t1, x1, res):
        self.tooling.commit()
        ratio = self.jac_ratio_trial
        self.energy["internal"] += 0.5 * float((self.f_n + self.f) @ (x1 - self.x_n).ravel())
        self.energy["hourglass"] += self.disc.hourglass_work(self.x_n, x1, self.Q_n)
        self.t_prev = self.t
        self.x_prev_step = x1 - self.x_n
        self.x_n = x1.copy()
        self.stress_n = res.stress.copy()
        self.ev_pl_n = res.ev_pl.copy()
        self.eps_pl_n = res.eps_pl.copy()
        self.surface_n = res.surface.copy()
        self.Q_n = self.disc.Q1.copy()
        self.density_n = self.card.fill_density * self.V0 / self.disc.V1
        self.f_n = self.f.copy()
        self.force_sum += self.fscale
        self.jac_ratio = ratio
        self.t = t1
        self.n_inc += 1
        self.hist_t.append(t1)
        names = self.case.punch_names
        tool = self.tooling
        self.hist_d.append(np.array([(1.0 if n.startswith("lower") else -1.0) *
                                     (tool.punch_z(n, t1) - tool.punch_z(n, 0.0)) for n in names]))
        self.hist_f.append(self.tooling.reactions(self.f))
        if t1 > 1.0 + 1e-12:        # after pressing: a failure surface reached is a crack risk
            new = np.isin(self.surface_n, CRACK_SURFACES) & np.isnan(self.crack_time)
            self.crack_time[new] = t1
            self.crack_surface[new] = self.surface_n[new]
        for step in self.case.steps:
            if abs(t1 - STEP_ENDS[step]) < 1e-12:
                self.steps.append({"name": STEP_STATE[step], "time": t1, "nodes": self.x_n.copy(),
                                   "density": self.density_n.copy(),
                                   "stress": self.disc.stress_out(self.stress_n).copy(),
                                   "ev_pl": self.ev_pl_n.copy()})

    def solution(self, status, message) -> Solution:
        card = self.card
        V = self.disc.volumes(self.x_n)
        density = card.fill_density * self.V0 / V
        s = self.stress_n
        p, q = pressure_and_mises(s)
        e = self.eps_pl_n
        peq = np.sqrt(2.0 / 3.0 * ((e[:, :3] ** 2).sum(axis=1) + 0.5 * (e[:, 3:] ** 2).sum(axis=1)))
        pb = np.array([card.pb(v) for v in self.ev_pl_n])
        jr = getattr(self, "jac_ratio", None)
        if jr is None:
            jr = self.disc.jacobian_ratio(self.x_n)
        return Solution(
            nodes_final=self.x_n.copy(), density=density,
            density_pl=card.fill_density * np.exp(self.ev_pl_n - card.ev_pl0), ev_pl=self.ev_pl_n.copy(),
            eq_plastic_strain=peq, p=p, q=q, pb=pb, surface=self.surface_n.astype(np.int8),
            jacobian_ratio=jr, stress=self.disc.stress_out(s).copy(), time=np.array(self.hist_t),
            punch_displacement=np.array(self.hist_d).reshape(-1, len(self.case.punch_names)),
            punch_force=np.array(self.hist_f).reshape(-1, len(self.case.punch_names)),
            punch_names=list(self.case.punch_names), status=status, message=message,
            n_increments=self.n_inc, n_newton_iterations=self.n_newton,
            wall_time_s=_time.perf_counter() - self.t_wall, timings=dict(self.timings), steps=list(self.steps),
            linear_stats=dict(getattr(self.linear, "stats", {})),
            crack_time=self.crack_time.copy(), crack_surface=self.crack_surface.copy(),
            ejection_travel=float(self.tooling.eject), energy=dict(self.energy))
