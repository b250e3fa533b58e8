"""The prismatic geometry keys of a case: outline, holes, regions, mirror.

``read_geometry(data, n_columns, fail) -> PrismGeometry`` reads and validates
the keys (format in ``docs/prismatic-parts.md``).  The die cavity is a 2-D
outline in (x, y), extruded along z; holes are core rods through it; each
region is the part of the cavity pressed by one column's punches; mirror
planes (vertical, so lines in (x, y)) cut the model down to a symmetric part.

A *loop* is a closed curve of straight edges and circular arcs, kept exactly
(:class:`Segment`, :class:`Loop`), counter-clockwise after reading.  The
validity checks (self-intersection, containment, overlaps, gaps) use shapely
on polygons whose arcs are discretised at the fixed angles ``k * ARC_STEP``
about their centre, so two loops sharing an arc share its discretisation; the
areas reported are exact (arcs integrated analytically, see
:func:`clipped_area`).  Every error goes through ``fail(key, msg)`` with the
dotted key of the offending value (``holes[0].circle.radius``,
``outline.path[3]``, ``regions[1]``, ``mirror[0].normal``) and what is allowed.

Units mm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..validation import Validator

#: two vertices of an arc lie at the same distance from its centre within this, relative
RADIUS_TOL = 1.0e-9
#: overlaps / gaps between regions, regions outside the outline: area tolerance relative to the outline's
AREA_TOL = 1.0e-9
#: holes closer than this (relative to the outline's bounding-box diagonal) touch
GAP_TOL = 1.0e-6
#: points of a reflected boundary lie on the original boundary within this (relative to the diagonal)
SYMMETRY_TOL = 1.0e-9
#: two unit normals closer than this are the same direction (collinear edges, tangent arcs)
NORMAL_TOL = 1.0e-9
#: arcs are discretised for the validity checks at the angles k * ARC_STEP about their centre
ARC_STEP = 2.0 * math.pi / 4096
LOOP_KINDS = ("circle", "polygon", "path")


# ---------------------------------------------------------------------------
# exact curves
# ---------------------------------------------------------------------------
def _cross(a, b) -> float:
    return a[0] * b[1] - a[1] * b[0]


@dataclass(frozen=True)
class Segment:
    """A straight edge (``centre`` None) or a circular arc from ``start`` to ``end``.

    Arcs: ``radius`` (mm) and ``sweep``, the signed angle (rad) swept about
    ``centre`` from start to end, positive counter-clockwise, 0 < |sweep| < 2 pi.
    ``key``: the case key the segment came from (for messages and diagnostics).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    key: str
    centre: tuple[float, float] | None = None
    radius: float = 0.0
    sweep: float = 0.0

    @property
    def is_arc(self) -> bool:
        return self.centre is not None

    @property
    def start_angle(self) -> float:
        return math.atan2(self.start[1] - self.centre[1], self.start[0] - self.centre[0])

    def point(self, t) -> np.ndarray:
        """(n, 2) points at parameters t in [0, 1] (t = 0, 1: exactly start, end)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a, b = np.asarray(self.start), np.asarray(self.end)
        if not self.is_arc:
            out = a + t[:, None] * (b - a)
        else:
            ang = self.start_angle + t * self.sweep
            out = np.asarray(self.centre) + self.radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        out[t == 0.0] = a
        out[t == 1.0] = b
        return out

    @property
    def length(self) -> float:
        if self.is_arc:
            return abs(self.sweep) * self.radius
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def reversed(self) -> "Segment":
        return Segment(self.end, self.start, self.key, self.centre, self.radius, -self.sweep)

    def green(self) -> float:
        """Integral of (x dy - y dx) / 2 along the segment (its share of a loop's signed area)."""
        if not self.is_arc:
            return 0.5 * _cross(self.start, self.end)
        d = (self.end[0] - self.start[0], self.end[1] - self.start[1])
        return 0.5 * (self.radius ** 2 * self.sweep + _cross(self.centre, d))

    def distance(self, pts) -> np.ndarray:
        """(n,) distance of points (n, 2) to the segment (the arc itself, not its circle)."""
        p = np.atleast_2d(np.asarray(pts, dtype=float))
        a, b = np.asarray(self.start), np.asarray(self.end)
        if not self.is_arc:
            d = b - a
            t = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
            return np.linalg.norm(p - (a + t[:, None] * d), axis=1)
        c = np.asarray(self.centre)
        rel = p - c
        ang = np.arctan2(rel[:, 1], rel[:, 0]) - self.start_angle
        if self.sweep > 0:
            frac = np.mod(ang, 2.0 * math.pi) / self.sweep
        else:
            frac = np.mod(-ang, 2.0 * math.pi) / -self.sweep
        on_arc = np.abs(np.linalg.norm(rel, axis=1) - self.radius)
        ends = np.minimum(np.linalg.norm(p - a, axis=1), np.linalg.norm(p - b, axis=1))
        return np.where(frac <= 1.0, on_arc, ends)

    def discretised(self) -> np.ndarray:
        """(k, 2): the start and, for an arc, the points at the angles k * ARC_STEP strictly inside
        it (not the end): the segment's share of a loop's check polygon."""
        start = np.array([self.start], dtype=float)
        if not self.is_arc:
            return start
        a0 = self.start_angle
        a1 = a0 + self.sweep
        lo, hi = min(a0, a1), max(a0, a1)
        ang = np.arange(math.floor(lo / ARC_STEP) + 1, math.ceil(hi / ARC_STEP)) * ARC_STEP
        ang = ang[(ang - lo > 1e-3 * ARC_STEP) & (hi - ang > 1e-3 * ARC_STEP)]
        if self.sweep < 0:
            ang = ang[::-1]
        pts = np.asarray(self.centre) + self.radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return np.concatenate([start, pts])

    def reflected(self, mirror: "Mirror") -> "Segment":
        f = mirror.reflect
        if not self.is_arc:
            return Segment(f(self.start), f(self.end), self.key)
        return Segment(f(self.start), f(self.end), self.key, f(self.centre), self.radius, -self.sweep)


@dataclass(frozen=True)
class Loop:
    """A closed curve, counter-clockwise: ``segments[i].end == segments[i + 1].start``.

    ``key``: its case key (``outline``, ``holes[1]``, ``regions[0]``); ``kind``: how it was
    given ('circle', 'polygon', 'path').  A circle is kept as two half-circle arcs.
    """

    key: str
    kind: str
    segments: tuple[Segment, ...]

    @property
    def vertices(self) -> np.ndarray:
        return np.array([s.start for s in self.segments], dtype=float)

    @property
    def area(self) -> float:
        """Enclosed area, mm2 (exact)."""
        return sum(s.green() for s in self.segments)

    def check_points(self) -> np.ndarray:
        """(k, 2) vertices of the loop's check polygon (arcs discretised at fixed angles)."""
        return np.concatenate([s.discretised() for s in self.segments])

    def polygon(self):
        import shapely

        return shapely.Polygon(self.check_points())

    def boundary_distance(self, pts) -> np.ndarray:
        return np.min([s.distance(pts) for s in self.segments], axis=0)

    def samples(self, n: int = 9) -> np.ndarray:
        """Points along the whole boundary: n per segment, ends included."""
        t = np.linspace(0.0, 1.0, n)
        return np.concatenate([s.point(t) for s in self.segments])

    def reflected(self, mirror: "Mirror") -> "Loop":
        return Loop(self.key, self.kind, tuple(s.reflected(mirror) for s in self.segments))


@dataclass(frozen=True)
class Mirror:
    """A vertical symmetry plane through ``point`` with unit ``normal``, pointing OUT of the
    modelled domain: the model keeps the points p with (p - point) . normal <= 0."""

    key: str
    point: tuple[float, float]
    normal: tuple[float, float]

    def side(self, pts) -> np.ndarray:
        """(n,) signed distance (p - point) . normal: <= 0 inside the modelled domain."""
        p = np.atleast_2d(np.asarray(pts, dtype=float))
        return (p - np.asarray(self.point)) @ np.asarray(self.normal)

    def reflect(self, p) -> tuple[float, float]:
        d = (p[0] - self.point[0]) * self.normal[0] + (p[1] - self.point[1]) * self.normal[1]
        return (p[0] - 2.0 * d * self.normal[0], p[1] - 2.0 * d * self.normal[1])


# ---------------------------------------------------------------------------
# exact areas of loops clipped by the mirror half-planes
# ---------------------------------------------------------------------------
def _clip(poly: list, q, n) -> list:
    """Sutherland-Hodgman: the part of the polygon with (p - q) . n <= 0 (signed area is the
    integral of the winding number over the half-plane, also for non-convex polygons)."""
    out = []
    m = len(poly)
    for i in range(m):
        a, b = poly[i], poly[(i + 1) % m]
        da = (a[0] - q[0]) * n[0] + (a[1] - q[1]) * n[1]
        db = (b[0] - q[0]) * n[0] + (b[1] - q[1]) * n[1]
        if da <= 0.0:
            out.append(a)
        if (da < 0.0 < db) or (db < 0.0 < da):
            t = da / (da - db)
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    return out


def _shoelace(poly: list) -> float:
    return 0.5 * sum(_cross(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))


def _disk_triangle(a, b, r: float) -> float:
    """Signed area of the disk |p| <= r intersected with the triangle (0, a, b)."""
    d = (b[0] - a[0], b[1] - a[1])
    aa = d[0] ** 2 + d[1] ** 2
    if aa == 0.0:
        return 0.0
    bb = 2.0 * (a[0] * d[0] + a[1] * d[1])
    cc = a[0] ** 2 + a[1] ** 2 - r * r
    ts = [0.0]
    disc = bb * bb - 4.0 * aa * cc
    if disc > 0.0:
        s = math.sqrt(disc)
        ts.extend(t for t in sorted(((-bb - s) / (2 * aa), (-bb + s) / (2 * aa))) if 0.0 < t < 1.0)
    ts.append(1.0)
    total = 0.0
    for t0, t1 in zip(ts, ts[1:]):
        p0 = (a[0] + t0 * d[0], a[1] + t0 * d[1])
        p1 = (a[0] + t1 * d[0], a[1] + t1 * d[1])
        tm = 0.5 * (t0 + t1)
        if (a[0] + tm * d[0]) ** 2 + (a[1] + tm * d[1]) ** 2 <= r * r:
            total += 0.5 * _cross(p0, p1)
        else:
            total += 0.5 * r * r * math.atan2(_cross(p0, p1), p0[0] * p1[0] + p0[1] * p1[1])
    return total


def _disk_polygon(c, r: float, poly: list) -> float:
    """Signed area of the disk (c, r) intersected with a polygon (triangle fan from c)."""
    rel = [(p[0] - c[0], p[1] - c[1]) for p in poly]
    return sum(_disk_triangle(rel[i], rel[(i + 1) % len(rel)], r) for i in range(len(rel)))


def clipped_area(loop: Loop, mirrors=()) -> float:
    """Exact area (mm2) of the part of ``loop`` on the kept side of every mirror plane.

    The loop is its chord polygon (arcs replaced by chords) plus, per arc, the
    circular segment between arc and chord (signed: + where the arc bulges
    out).  The clipped chord polygon's area is a shoelace sum; each clipped
    segment is the disk intersected with a convex polygon (the disk's
    bounding square cut by the chord and the planes), integrated exactly.
    """
    chord = [s.start for s in loop.segments]
    for m in mirrors:
        chord = _clip(chord, m.point, m.normal)
    total = _shoelace(chord) if len(chord) >= 3 else 0.0
    for s in loop.segments:
        if not s.is_arc:
            continue
        c, r = s.centre, s.radius
        h = 1.5 * r
        box = [(c[0] - h, c[1] - h), (c[0] + h, c[1] - h), (c[0] + h, c[1] + h), (c[0] - h, c[1] + h)]
        # keep the side of the chord line holding the arc: n points away from it
        mid = s.point(0.5)[0]
        d = (s.end[0] - s.start[0], s.end[1] - s.start[1])
        n = (d[1], -d[0])
        if (mid[0] - s.start[0]) * n[0] + (mid[1] - s.start[1]) * n[1] > 0.0:
            n = (-n[0], -n[1])
        poly = _clip(box, s.start, n)
        for m in mirrors:
            poly = _clip(poly, m.point, m.normal)
        if len(poly) >= 3:
            total += math.copysign(_disk_polygon(c, r, poly), s.sweep)
    return total


# ---------------------------------------------------------------------------
# the geometry
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PrismGeometry:
    """The validated prismatic geometry, exact (straight edges and arcs), loops counter-clockwise.

    ``outline``: the die cavity; ``holes``: core rods; ``regions``: one loop per
    column (the outline itself when the case gave none); ``region_inner[k]``:
    the loops cut out of region k's loop, as ``('hole', i)`` / ``('region', j)``
    (the loops directly inside it); ``mirrors``: the symmetry planes;
    ``region_images[i][k]``: the region that mirror i maps region k onto.
    ``full_area``: area of outline minus holes (mm2); ``modelled_area``: the part
    kept by the mirror planes; ``region_area``: per region, its kept area.
    ``scale``: the diagonal of the outline's bounding box (mm), for tolerances.
    """

    outline: Loop
    holes: tuple[Loop, ...]
    regions: tuple[Loop, ...]
    region_inner: tuple[tuple[tuple[str, int], ...], ...]
    mirrors: tuple[Mirror, ...]
    region_images: tuple[tuple[int, ...], ...]
    full_area: float
    modelled_area: float
    region_area: tuple[float, ...]
    scale: float
    regions_given: bool = True

    @property
    def n_regions(self) -> int:
        return len(self.regions)

    @property
    def area_fraction(self) -> float:
        """Modelled area over the whole part's area (theta / 2 pi for a sector of a ring)."""
        return self.modelled_area / self.full_area

    def region_areas(self) -> np.ndarray:
        """(n_regions,) area (mm2) of each region within the modelled domain (after mirror clipping)."""
        return np.array(self.region_area, dtype=float)

    def domain_polygon(self):
        """The modelled domain as a shapely polygon (arcs discretised; for plots and checks)."""

        dom = self.outline.polygon()
        for h in self.holes:
            dom = dom.difference(h.polygon())
        for m in self.mirrors:
            dom = dom.intersection(_half_plane_polygon(m, self.outline, self.scale))
        return dom


def _half_plane_polygon(m: Mirror, outline: Loop, scale: float):
    """The kept side of a mirror plane as a shapely rectangle much larger than the outline."""
    import shapely

    big = 10.0 * scale + float(np.max(np.abs(outline.vertices))) + abs(m.point[0]) + abs(m.point[1])
    q, n = np.asarray(m.point), np.asarray(m.normal)
    t = np.array([-n[1], n[0]])
    pts = [q + big * t, q - big * t, q - big * t - 2 * big * n, q + big * t - 2 * big * n]
    return shapely.Polygon([tuple(p) for p in pts])


def read_geometry(data: dict, n_columns: int, fail) -> PrismGeometry:
    """Read and validate the keys ``outline``, ``holes``, ``regions``, ``mirror`` of a case mapping.

    ``n_columns``: the number of columns (one region per column).  ``fail(key, msg)`` raises;
    other keys of ``data`` are ignored.
    """
    return _Reader(fail).geometry(data, n_columns)


class _Reader(Validator):
    """The geometry keys, on the shared checks of :mod:`solver.validation`; failures go to ``fail``."""

    def __init__(self, fail):
        super().__init__("<geometry>")
        self._fail_cb = fail

    def fail(self, key: str, msg: str):
        self._fail_cb(key, msg)
        raise ValueError(f"{key}: {msg}")         # fail must raise; never go on with bad input

    def point(self, key, value) -> tuple[float, float]:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            self.fail(key, f"must be a point [x, y] in mm (got {value!r})")
        return (self.number(f"{key}[0]", value[0], unit="mm"), self.number(f"{key}[1]", value[1], unit="mm"))

    def listing(self, key, value, what):
        if not isinstance(value, (list, tuple)):
            self.fail(key, f"must be a list of {what} (got {value!r})")
        return value

    # ---- loops ---------------------------------------------------------------
    def loop(self, key, value) -> Loop:
        what = "a loop ({circle: {centre: [x, y], radius: r}}, {polygon: [[x, y], ...]} or {path: [...]})"
        value = self.mapping(key, value, LOOP_KINDS, what)
        given = [k for k in LOOP_KINDS if k in value]
        if len(given) != 1:
            self.fail(key, f"must be {what}: exactly one of circle, polygon, path (got {sorted(value, key=str)})")
        kind = given[0]
        if kind == "circle":
            segs = self.circle(f"{key}.circle", value["circle"])
        elif kind == "polygon":
            segs = self.polygon(f"{key}.polygon", value["polygon"])
        else:
            segs = self.path(f"{key}.path", value["path"])
        loop = Loop(key, kind, tuple(segs))
        return self.checked(loop)

    def circle(self, key, value):
        value = self.mapping(key, value, ("centre", "radius"), "a circle")
        for k in ("centre", "radius"):
            if k not in value:
                self.fail(f"{key}.{k}", "is required")
        c = self.point(f"{key}.centre", value["centre"])
        r = self.number(f"{key}.radius", value["radius"], 0.0, lo_open=True, unit="mm")
        a, b = (c[0] + r, c[1]), (c[0] - r, c[1])
        if a == b or a == c:
            self.fail(f"{key}.radius", f"is too small against the centre's coordinates (got {r:g})")
        return [Segment(a, b, key, c, r, math.pi), Segment(b, a, key, c, r, math.pi)]

    def vertices_ok(self, key, pts, keys):
        """Consecutive vertices distinct (also last -> first)."""
        for i in range(len(pts)):
            j = (i + 1) % len(pts)
            if pts[i] == pts[j]:
                if j == 0:
                    self.fail(keys[i], "repeats the first vertex: do not close the loop, it is closed implicitly")
                self.fail(keys[j], "repeats the vertex before it (consecutive vertices must differ)")

    def polygon(self, key, value):
        value = self.listing(key, value, "vertices [x, y]")
        if len(value) < 3:
            self.fail(key, f"needs at least 3 vertices (got {len(value)})")
        pts = [self.point(f"{key}[{i}]", v) for i, v in enumerate(value)]
        keys = [f"{key}[{i}]" for i in range(len(pts))]
        self.vertices_ok(key, pts, keys)
        return [Segment(pts[i], pts[(i + 1) % len(pts)], keys[i]) for i in range(len(pts))]

    def path(self, key, value):
        value = self.listing(key, value, "vertices [x, y] and {arc: {centre: [x, y]}} items")
        pts, keys, arcs = [], [], {}       # arcs[vertex index] = (item index, item): the edge after it
        for i, item in enumerate(value):
            if isinstance(item, dict):
                ik = f"{key}[{i}]"
                item = self.mapping(ik, item, ("arc",), "an arc item {arc: {centre: [x, y], ccw: true|false}}")
                if "arc" not in item:
                    self.fail(f"{ik}.arc", "is required")
                if not pts:
                    self.fail(ik, "a path starts with a vertex [x, y]; an arc item stands between two vertices "
                                  "(after the last one: the closing edge)")
                if len(pts) - 1 in arcs:
                    self.fail(ik, "follows another arc item: put a vertex [x, y] between two arcs")
                arc = self.mapping(f"{ik}.arc", item["arc"], ("centre", "ccw"), "an arc")
                if "centre" not in arc:
                    self.fail(f"{ik}.arc.centre", "is required (the arc's centre [x, y], mm)")
                c = self.point(f"{ik}.arc.centre", arc["centre"])
                ccw = arc.get("ccw")
                if ccw is not None:
                    self.boolean(f"{ik}.arc.ccw", ccw)
                arcs[len(pts) - 1] = (i, c, ccw)
            else:
                pts.append(self.point(f"{key}[{i}]", item))
                keys.append(f"{key}[{i}]")
        if len(pts) < 3 and not (len(pts) == 2 and arcs):
            self.fail(key, f"needs at least 3 vertices, or 2 joined by an arc (got {len(pts)} vertices)")
        self.vertices_ok(key, pts, keys)
        segs = []
        for v in range(len(pts)):
            a, b = pts[v], pts[(v + 1) % len(pts)]
            if v not in arcs:
                segs.append(Segment(a, b, keys[v]))
                continue
            i, c, ccw = arcs[v]
            ik = f"{key}[{i}].arc"
            ra, rb = math.hypot(a[0] - c[0], a[1] - c[1]), math.hypot(b[0] - c[0], b[1] - c[1])
            if min(ra, rb) == 0.0:
                self.fail(f"{ik}.centre", f"coincides with an end of the arc {a} -> {b}")
            if abs(ra - rb) > RADIUS_TOL * max(ra, rb):
                self.fail(f"{ik}.centre", f"must be equally far from the arc's ends {list(a)} and {list(b)} "
                                          f"(within {RADIUS_TOL:g} relative; distances {ra:.12g} and {rb:.12g} mm)")
            ua, ub = (a[0] - c[0], a[1] - c[1]), (b[0] - c[0], b[1] - c[1])
            phi = math.atan2(_cross(ua, ub), ua[0] * ub[0] + ua[1] * ub[1])     # (-pi, pi]
            if ccw is None:
                if abs(abs(phi) - math.pi) <= 1e-9:
                    self.fail(f"{ik}", "is a half circle: give ccw: true or false (the direction from "
                                       f"{list(a)} to {list(b)})")
            elif ccw and phi <= 0.0:
                phi += 2.0 * math.pi
            elif not ccw and phi >= 0.0:
                phi -= 2.0 * math.pi
            segs.append(Segment(a, b, ik, c, 0.5 * (ra + rb), phi))
        return segs

    def checked(self, loop: Loop) -> Loop:
        """Orientation (made counter-clockwise), zero area, self-intersection."""
        import shapely

        area = loop.area
        v = loop.check_points()
        span = float(np.max(np.ptp(v, axis=0)))
        tiny = 1e-12 * span * span
        poly = shapely.Polygon(v)
        if not poly.is_valid:
            if shapely.make_valid(poly).area <= tiny:
                self.fail(loop.key, "encloses zero area (a degenerate loop)")
            from shapely.validation import explain_validity

            why = explain_validity(poly)
            self.fail(loop.key, f"must be a simple closed curve: it intersects itself ({why})")
        if not abs(area) > tiny:
            self.fail(loop.key, "encloses zero area (a degenerate loop)")
        if area < 0.0:
            loop = Loop(loop.key, loop.kind, tuple(s.reversed() for s in reversed(loop.segments)))
        return loop

    # ---- the whole geometry ----------------------------------------------------
    def geometry(self, data: dict, n_columns: int) -> PrismGeometry:
        import shapely

        if not isinstance(data, dict):
            self.fail("outline", "the case must be a mapping with an outline")
        if isinstance(n_columns, bool) or not isinstance(n_columns, int) or n_columns < 1:
            self.fail("columns", f"needs at least one column (got {n_columns!r})")
        if "outline" not in data:
            self.fail("outline", "is required: the die cavity, a loop")
        outline = self.loop("outline", data["outline"])
        opoly = outline.polygon()
        bx0, by0, bx1, by1 = opoly.bounds
        scale = math.hypot(bx1 - bx0, by1 - by0)
        atol = AREA_TOL * outline.area
        gap = GAP_TOL * scale

        holes = []
        for i, h in enumerate(self.listing("holes", data.get("holes") or [], "loops (core rods)")):
            holes.append(self.loop(f"holes[{i}]", h))
        hpolys = [h.polygon() for h in holes]
        border = opoly.exterior
        shapely.prepare(border)
        for hp in hpolys:
            shapely.prepare(hp)
        for i, hp in enumerate(hpolys):
            if hp.intersection(opoly).area <= atol:
                self.fail(f"holes[{i}]", "lies outside the outline (a hole must lie strictly inside it)")
            if not opoly.contains(hp) or shapely.dwithin(border, hp, gap):
                self.fail(f"holes[{i}]", "crosses or touches the outline (a hole must lie strictly inside it)")
            for j in range(i):
                if shapely.dwithin(hpolys[j], hp, gap):
                    what = "overlaps" if hp.intersection(hpolys[j]).area > atol else "touches"
                    self.fail(f"holes[{i}]", f"{what} holes[{j}] (holes must keep apart)")

        regions, given = self.regions(data, n_columns, outline)
        rpolys = [r.polygon() for r in regions]
        inner = self.nesting(regions, rpolys, holes, hpolys, atol)
        self.partition(regions, rpolys, inner, hpolys, opoly, atol)

        mirrors = []
        for i, m in enumerate(self.listing("mirror", data.get("mirror") or [],
                                           "planes {point: [x, y], normal: [nx, ny]}")):
            mirrors.append(self.mirror(f"mirror[{i}]", m, mirrors, SYMMETRY_TOL * scale))
        images = tuple(self.symmetry(m, outline, holes, regions, scale) for m in mirrors)

        full = outline.area - sum(h.area for h in holes)
        modelled = clipped_area(outline, mirrors) - sum(clipped_area(h, mirrors) for h in holes)
        if modelled <= AREA_TOL * full:
            self.fail("mirror", "the planes leave nothing of the part to model (the model keeps the side each "
                                "normal points away from)")
        region_area = []
        for k, r in enumerate(regions):
            a = clipped_area(r, mirrors)
            for kind, j in inner[k]:
                a -= clipped_area(holes[j] if kind == "hole" else regions[j], mirrors)
            region_area.append(a if a > atol else 0.0)        # a region mirrored onto another: 0
        return PrismGeometry(outline, tuple(holes), tuple(regions), inner, tuple(mirrors), images,
                             full, modelled, tuple(region_area), scale, given)

    def regions(self, data, n_columns, outline):
        if data.get("regions") is None:
            if n_columns != 1:
                self.fail("regions", f"are required with more than one column: one loop per column "
                                     f"({n_columns} columns)")
            return (Loop("regions[0]", outline.kind, outline.segments),), False
        value = self.listing("regions", data["regions"], "loops, one per column in column order")
        if len(value) != n_columns:
            self.fail("regions", f"needs one loop per column in column order: {n_columns} "
                                 f"column{'s' if n_columns != 1 else ''}, got {len(value)} regions")
        return tuple(self.loop(f"regions[{k}]", r) for k, r in enumerate(value)), True

    def nesting(self, regions, rpolys, holes, hpolys, atol):
        """Per region, the hole and region loops directly inside its loop (cut out of it)."""
        inside = {k: [] for k in range(len(regions))}          # all loops inside region k's loop
        for k, rp in enumerate(rpolys):
            for h, hp in enumerate(hpolys):
                common = rp.intersection(hp).area
                if common <= atol:
                    continue
                if hp.difference(rp).area <= atol:
                    inside[k].append(("hole", h))
                elif rp.difference(hp).area <= atol:
                    self.fail(f"regions[{k}]", f"lies inside holes[{h}] (a region is pressed powder)")
                else:
                    self.fail(f"regions[{k}]", f"partly covers holes[{h}] ({common:.6g} mm2): a region's loop "
                                               "either encloses a hole whole (it is cut out) or keeps out of it")
            for j, jp in enumerate(rpolys):
                if j == k:
                    continue
                common = rp.intersection(jp).area
                if common <= atol:
                    continue
                j_in_k = jp.difference(rp).area <= atol
                k_in_j = rp.difference(jp).area <= atol
                if j_in_k and k_in_j:
                    self.fail(f"regions[{max(j, k)}]", f"is the same loop as regions[{min(j, k)}]")
                if j_in_k:
                    inside[k].append(("region", j))
                elif not k_in_j and j < k:
                    self.fail(f"regions[{k}]", f"overlaps regions[{j}] by {common:.6g} mm2: regions must not "
                                               "overlap (a region's loop may enclose another region's loop "
                                               "whole, which is then cut out of it)")
        out = []
        for k in range(len(regions)):
            loops = inside[k]
            poly = {("hole", h): hpolys[h] for h in range(len(hpolys))}
            poly.update({("region", j): rpolys[j] for j in range(len(rpolys))})
            direct = [a for a in loops
                      if not any(b != a and poly[a].difference(poly[b]).area <= atol for b in loops)]
            out.append(tuple(sorted(direct)))
        return tuple(out)

    def partition(self, regions, rpolys, inner, hpolys, opoly, atol):
        """Each region's loop less the loops directly inside it: inside the outline, and together
        (they are disjoint or nested, as nesting checked) covering the outline minus the holes."""
        import shapely

        effective = []
        for k, rp in enumerate(rpolys):
            e = rp
            for kind, j in inner[k]:
                e = e.difference(hpolys[j] if kind == "hole" else rpolys[j])
            if e.area <= atol:
                self.fail(f"regions[{k}]", "has no area left once the loops inside it are cut out")
            out = e.area - e.intersection(opoly).area
            if out > atol:
                self.fail(f"regions[{k}]", f"sticks out of the outline by {out:.6g} mm2 (regions must lie "
                                           "inside the outline)")
            effective.append(e)
        dom_area = opoly.area - sum(h.area for h in hpolys)
        if dom_area - sum(e.area for e in effective) > atol:
            dom = opoly.difference(shapely.union_all(hpolys)) if hpolys else opoly
            rest = dom.difference(shapely.union_all(effective))
            p = max(getattr(rest, "geoms", [rest]), key=lambda g: g.area).representative_point()
            self.fail("regions", f"leave a gap of {rest.area:.6g} mm2 near ({p.x:.6g}, {p.y:.6g}): the regions "
                                 "must cover the outline minus the holes")

    def mirror(self, key, value, before, tol) -> Mirror:
        value = self.mapping(key, value, ("point", "normal"), "a symmetry plane")
        for k in ("point", "normal"):
            if k not in value:
                self.fail(f"{key}.{k}", "is required")
        q = self.point(f"{key}.point", value["point"])
        n = self.point(f"{key}.normal", value["normal"])
        length = math.hypot(*n)
        if not length > 0.0:
            self.fail(f"{key}.normal", "must be a non-zero vector [nx, ny] (pointing out of the modelled side)")
        n = (n[0] / length, n[1] / length)
        m = Mirror(key, q, n)
        for other in before:
            same_line = abs(_cross(n, other.normal)) <= NORMAL_TOL and abs(other.side([q])[0]) <= tol
            if same_line:
                self.fail(key, f"lies on the plane of {other.key} (give each symmetry plane once)")
        return m

    def symmetry(self, m: Mirror, outline: Loop, holes, regions, scale) -> tuple[int, ...]:
        tol = SYMMETRY_TOL * scale

        def onto(loop: Loop, candidates):
            pts = loop.reflected(m).samples()
            for j, c in enumerate(candidates):
                if np.max(c.boundary_distance(pts)) <= tol:
                    return j
            return None

        if onto(outline, [outline]) is None:
            self.fail(m.key, "is not a symmetry plane of the outline (its reflection of the outline differs)")
        for i, h in enumerate(holes):
            if onto(h, holes) is None:
                self.fail(m.key, f"is not a symmetry plane of the holes: the reflection of holes[{i}] is no hole")
        images = []
        for k, r in enumerate(regions):
            j = onto(r, regions)
            if j is None:
                self.fail(m.key, f"is not a symmetry plane of the regions: the reflection of regions[{k}] is "
                                 "no region")
            images.append(j)
        return tuple(images)
