"""The workflow's configuration checked before any work: every refusal names the config key.

``schema_error(config, schema_path)``: the first violation of the JSON schema, as one line
naming the key, the value and what is allowed (or None).  The Snakefile asks it before
Snakemake's own validation (which fills the defaults) so that a user reads one clear line.

``check_config(config)``: what the schema cannot express, on the validated config (defaults
filled): a parameter both calibrated and fixed, bounds reversed, a start outside its bounds,
a bound, start or fixed value the material card or the case refuses, a case file that does
not load (a mesh too large included), files that do not exist, a manifest without its plan,
a demo region outside the part's section, a truth given twice or not at all, lab tests and
press records that do not fit the case.  Raises :class:`ConfigError`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from solver.card import CardError


class ConfigError(ValueError):
    """A configuration the workflow cannot run: the message names the key and what is allowed."""


def _key(path) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


def files_giving(message: str, files) -> list:
    """Of the config files (merged in order, later ones winning), those that give the key a refusal
    names ('config KEY ...', the unexpected key of an additionalProperties error appended): the
    last one to give it first; [] when none does (a schema default, or no key in the message)."""
    import re

    import yaml

    found = re.match(r"config ([^\s:=]+)", str(message))
    if not found or found.group(1) == "(top level)":
        return []
    parts = found.group(1).split(".")
    extra = re.search(r"\('([^']+)' was unexpected\)", str(message))
    if extra:
        parts.append(extra.group(1))
    hits = []
    for f in files:
        try:
            node = yaml.safe_load(Path(f).read_text())
        except (OSError, yaml.YAMLError):
            continue
        for part in parts:
            if isinstance(node, dict) and part in node:
                node = node[part]
            elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
                node = node[int(part)]
            else:
                break
        else:
            hits.append(f)
    return hits[::-1]


def schema_error(config: dict, schema_path) -> str | None:
    """The schema's most relevant violation as 'config KEY = VALUE: what is wrong (allowed)'."""
    import jsonschema
    import yaml

    schema = yaml.safe_load(Path(schema_path).read_text())
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(config))
    if error is None:
        return None
    where = _key(error.absolute_path)
    described = error.schema.get("description") if isinstance(error.schema, dict) else None
    value = "" if not error.absolute_path else f" = {error.instance!r}"
    if error.validator == "additionalProperties":
        allowed = ", ".join(sorted(error.schema.get("properties", {})))
        return f"config {where}: {error.message}" + (f" (allowed keys: {allowed})" if allowed else "")
    hint = ""
    if error.validator == "type" and isinstance(error.instance, str) and _yaml_text_number(error.instance):
        # YAML 1.1 (PyYAML, Snakemake's reader) reads 1e-2 as text: only 1.0e-2 or 0.01 are numbers
        hint = f"; YAML reads {error.instance} as text: write it with a point, e.g. {float(error.instance)!r}"
    return (f"config {where}{value}: {error.message}{hint}"
            + (f" ({' '.join(described.split())})" if described else ""))


def _yaml_text_number(text: str) -> bool:
    """Whether text is a number that YAML 1.1 keeps as a string (an exponent without a point)."""
    try:
        float(text)
    except ValueError:
        return False
    return "e" in text.lower() and "." not in text


def _exists(path, key):
    if not Path(path).is_file():
        raise ConfigError(f"config {key} = {path!r}: no such file")


def _case(path, key, mesh_size=None):
    """The case of ``path`` (mesh size replaced if given); its errors named by ``key``."""
    from solver.fe.case import load_case

    _exists(path, key)
    try:
        case = load_case(path)
        if mesh_size is not None:
            data = case.to_dict()
            data["mesh"]["size"] = float(mesh_size)
            case = load_case(data, source=f"{path} with mesh.size {mesh_size:g} mm")
    except CardError as exc:
        raise ConfigError(f"config {key}: {exc}") from None
    return case


def _design_value(case, values, key):
    """The case at design values; the card's or the case's refusal named by ``key``."""
    from solver.fe.case import with_design_values

    try:
        with_design_values(case, values)
    except CardError as exc:
        raise ConfigError(f"config {key}: not a valid value of the material or the walls ({exc})") from None


def _parameters(cal, case):
    both = sorted(set(cal["parameters"]) & set(cal.get("fixed", {})))
    if both:
        raise ConfigError(f"config calibration: {', '.join(both)} both in calibration.parameters and in "
                          "calibration.fixed; a parameter is either calibrated or fixed")
    fixed = {k: float(v) for k, v in cal.get("fixed", {}).items()}
    for name, value in fixed.items():
        _design_value(case, {name: value}, f"calibration.fixed.{name} = {value:g}")
    for n, q in cal["parameters"].items():
        if not q["lower"] < q["upper"]:
            raise ConfigError(f"config calibration.parameters.{n}: lower ({q['lower']}) must be < upper ({q['upper']})")
        if not q["lower"] <= q["start"] <= q["upper"]:
            raise ConfigError(f"config calibration.parameters.{n}.start = {q['start']} lies outside "
                              f"[{q['lower']}, {q['upper']}]")
        for bound in ("lower", "upper", "start"):
            _design_value(case, {**fixed, n: q[bound]}, f"calibration.parameters.{n}.{bound} = {q[bound]:g}")
    extra = sorted(set(cal.get("precision", {})) - set(cal["parameters"]))
    if extra:
        raise ConfigError(f"config calibration.precision names {', '.join(extra)}, which are not calibrated "
                          f"(calibration.parameters: {', '.join(cal['parameters'])})")


def _method(cal):
    allowed = {"gauss_newton": ["wls"], "rsm": ["ssr", "r"]}[cal["method"]]
    if cal["objective"] not in allowed:
        default = " (the schema's default, which is gauss_newton's: give calibration.objective)" \
            if cal["objective"] == "wls" else ""
        raise ConfigError(f"config calibration.objective = {cal['objective']!r}{default} does not go with method "
                          f"{cal['method']!r}; allowed: {', '.join(allowed)}")
    demo = cal["measurement"].get("demo", {})
    for key, given in (("lab_tests", cal.get("lab_tests")), ("press_record", cal.get("press_record")),
                       ("measurement.demo.lab_test_plan", demo.get("lab_test_plan")),
                       ("measurement.demo.press_plan", demo.get("press_plan"))):
        if given and cal["method"] != "gauss_newton":
            raise ConfigError(f"config calibration.{key} needs method gauss_newton (the rsm method fits the map only)")


def _lab_tests(cal, case, path, key, require_values=True):
    """The sheet, and its strength tests against the card at the start values (a path that cannot
    fail on the shear side is refused here, not at the first step)."""
    from capfit.labtests import LabTestError, check_lab_tests, read_lab_tests
    from solver.fe.case import with_design_values

    start = {**cal.get("fixed", {}), **{n: q["start"] for n, q in cal["parameters"].items()}}
    try:
        check_lab_tests(read_lab_tests(path, require_values=require_values), with_design_values(case, start).material)
    except LabTestError as exc:
        raise ConfigError(f"config calibration.{key}: {exc}") from None


def _press_record(cal, case, path, key, require_values=True):
    """The press record (or plan) against the calibration case's punches and strokes."""
    from capfit.press import EJECTION, PressRecordError, read_press_record

    names = list(case.punch_names) + ([EJECTION] if "ejection" in case.steps else [])
    try:
        readings = read_press_record(path, punch_names=names, require_values=require_values)
    except PressRecordError as exc:
        ejection_row = f"{EJECTION!r} is not a punch" in str(exc)
        hint = " (an ejection row needs steps [pressing, unloading, ejection])" if ejection_row else ""
        raise ConfigError(f"config calibration.{key}: {exc}{hint}") from None
    pb = case.material.pb_at_density(case.part_density)
    reach: dict[str, tuple[float, float]] = {}      # punch -> (largest displacement read, stroke), mm
    for rd in readings:
        _punch_pressure(case, rd, path, key, pb)
        if rd.punch == EJECTION:
            travel = case.ejection_travel
            if rd.displacement > travel + 1e-9:
                raise ConfigError(f"config calibration.{key}: {path}, line {rd.line}, column "
                                  f"displacement_mm: {rd.displacement:g} mm is beyond the ejection travel "
                                  f"({travel:g} mm in {cal['fe_case']})")
            continue
        side, k = rd.punch.split("_")
        col = case.columns[int(k)]
        face = col.lower_z if side == "lower" else col.upper_z
        stroke = abs(face(1.0) - face(0.0))
        if stroke <= 1e-12:
            raise ConfigError(f"config calibration.{key}: {path}, line {rd.line}, column punch: {rd.punch} does not "
                              f"move in {cal['fe_case']} (a single-action case's lower punch holds still), so "
                              "its force has no displacement of its own to be read at; record the punches that move "
                              f"(or calibrate without this record: calibration.{key}: null in an overlay)")
        if rd.displacement > stroke + 1e-9:
            raise ConfigError(f"config calibration.{key}: {path}, line {rd.line}, column "
                              f"displacement_mm: {rd.displacement:g} mm is beyond the stroke of {rd.punch} "
                              f"({stroke:g} mm in {cal['fe_case']})")
        reach[rd.punch] = (max(rd.displacement, reach.get(rd.punch, (0.0, 0.0))[0]), stroke)
    for punch, (largest, stroke) in reach.items():
        # the force rises over the stroke's last part: a record that stops in its first 5 % is one in
        # other units (metres), not a press record
        if largest < MIN_RECORDED_STROKE * stroke:
            raise ConfigError(f"config calibration.{key}: {path}, column displacement_mm: every reading of {punch} "
                              f"lies within the first {MIN_RECORDED_STROKE:.0%} of its {stroke:g} mm stroke (the "
                              f"largest {largest:g} mm): give the punch displacement in mm from the fill position "
                              "(is it in metres?)")


#: a punch's readings must reach beyond this fraction of its stroke (a record in metres stays below it)
MIN_RECORDED_STROKE = 0.05
#: MPa: a mean punch pressure above this is a force in other units (N for kN); compaction tools
#: stand about 2000 MPa, and the lab tests' stresses are checked against the same figure
MAX_PUNCH_PRESSURE = 5000.0
#: a punch's mean pressure is at most this many times the card's cap pressure pb at the part's final
#: density: wall friction raises it (the ring's upper punch: 630 MPa against pb 481, 1.3 times)
PUNCH_OVER_CAP = 5.0


def _face_area(case, punch) -> float:
    """Face area (mm2) of a punch (the case's column_areas), or of the lower punches together for ``ejection``."""
    from capfit.press import EJECTION

    areas = case.column_areas()
    return sum(areas) if punch == EJECTION else areas[int(punch.split("_")[1])]


def _punch_pressure(case, rd, path, key, pb) -> None:
    """Refuse a reading whose force is an impossible mean pressure on its punch's face (wrong units);
    pb: the card's cap pressure at the part's final density (MPa)."""
    if not rd.force == rd.force:          # a plan's empty force
        return
    area = _face_area(case, rd.punch)
    pressure = 1000.0 * rd.force / area if area > 0 else 0.0    # 0: a region mirrored onto another
    if pressure > MAX_PUNCH_PRESSURE:
        raise ConfigError(f"config calibration.{key}: {path}, line {rd.line}, column force_kN: {rd.force:g} kN on "
                          f"{rd.punch} (face {area:.4g} mm2) is a mean pressure of {pressure:.4g} MPa, above "
                          f"{MAX_PUNCH_PRESSURE:g} MPa: give the force in kN (a force in N is 1000 times too large)")
    if pressure > PUNCH_OVER_CAP * pb:
        raise ConfigError(f"config calibration.{key}: {path}, line {rd.line}, column force_kN: {rd.force:g} kN on "
                          f"{rd.punch} (face {area:.4g} mm2) is a mean pressure of {pressure:.4g} MPa, more than "
                          f"{PUNCH_OVER_CAP:g} times the card's cap pressure at the part's final density (pb "
                          f"{pb:.4g} MPa), which no wall friction explains: is the column a pressure in MPa, or the "
                          "force in another unit? (force_kN is the punch's force in kN)")


def _section(case):
    """(r_min, r_max, z_min, z_max) of an axisymmetric part's section at the end of pressing, mm."""
    cols = case.columns
    return (min(c.r0 for c in cols), max(c.r1 for c in cols),
            min(c.lower_z(1.0) for c in cols), max(c.upper_z(1.0) for c in cols))


def _prism_section(case, plane, key):
    """A prismatic part's section on the measured plane at the end of pressing, as a shapely
    polygon in (s, z): per column, the stretches of the plane's line inside its region (holes and
    inner regions cut out) times its final punch-face heights."""
    import numpy as np
    import shapely

    g = case.geometry
    p0, d = np.asarray(plane["point"], float), np.asarray(plane["direction"], float)
    if not np.linalg.norm(d) > 0:
        raise ConfigError(f"config {key}.direction = {plane['direction']}: must not be zero")
    d = d / np.linalg.norm(d)
    line = shapely.LineString([p0 - 4 * g.scale * d, p0 + 4 * g.scale * d])
    loops = {"hole": g.holes, "region": g.regions}
    parts = []
    for k, c in enumerate(case.columns):
        area = g.regions[k].polygon()
        for kind, i in g.region_inner[k]:
            area = area.difference(loops[kind][i].polygon())
        for h in g.holes:
            area = area.difference(h.polygon())
        cut = area.intersection(line)
        for seg in getattr(cut, "geoms", [cut]):
            if seg.is_empty or seg.length == 0:
                continue
            s = (np.asarray(shapely.get_coordinates(seg)) - p0) @ d
            parts.append(shapely.box(s.min(), c.lower_z(1.0), s.max(), c.upper_z(1.0)))
    if not parts:
        raise ConfigError(f"config {key}: the plane through {list(p0)} along {list(d)} misses the part "
                          f"({case.source})")
    return shapely.unary_union(parts)


def _inside(region, case, key, plane=None):
    """Refuse a measured region (axis -> (lo, hi) mm) that leaves the part's final section."""
    for axis in ("r", "z"):
        a, b = region[axis]
        if not a < b:
            raise ConfigError(f"config {key}.{axis} = [{a:g}, {b:g}]: the first value must be the smaller")
    if plane is not None:
        import shapely

        section = _prism_section(case, plane, key.rsplit(".", 2)[0] + ".section")
        box = shapely.box(region["r"][0], region["z"][0], region["r"][1], region["z"][1])
        if not section.buffer(1e-9).covers(box):
            lo_s, lo_z, hi_s, hi_z = section.bounds
            raise ConfigError(f"config {key} = r {list(region['r'])}, z {list(region['z'])} mm leaves the part's "
                              f"section on the measured plane (r is the distance along it; the section spans "
                              f"r {lo_s:.4g}..{hi_s:.4g}, z {lo_z:.4g}..{hi_z:.4g} mm, with steps and holes) "
                              f"({case.source})")
        return
    r0, r1, z0, z1 = _section(case)
    for axis, lo, hi in (("r", r0, r1), ("z", z0, z1)):
        a, b = region[axis]
        if a < lo - 1e-9 or b > hi + 1e-9:
            raise ConfigError(f"config {key}.{axis} = [{a:g}, {b:g}] mm leaves the part's section, "
                              f"{axis} in [{lo:g}, {hi:g}] mm at the end of pressing ({case.source})")
    # inside the bounding box is not inside a stepped section: each column the region's r range
    # crosses must span its z range (photos in the empty corner of a flange were given made-up
    # densities, and the comparison then failed with a traceback)
    (a, b), (c, d) = region["r"], region["z"]
    for col in case.columns:
        if min(b, col.r1) - max(a, col.r0) <= 1e-9:
            continue
        lo, hi = col.lower_z(1.0), col.upper_z(1.0)
        if c < lo - 1e-9 or d > hi + 1e-9:
            raise ConfigError(f"config {key} = r [{a:g}, {b:g}], z [{c:g}, {d:g}] mm leaves the part's section: "
                              f"at r {col.r0:g}..{col.r1:g} mm the part spans z {lo:g}..{hi:g} mm at the end of "
                              f"pressing ({case.source}); measure within one level, or give each level its own map")


def _plan_inside(path, key, case, plane=None):
    """The plan's measured region (its edges) inside the part's section."""
    from capfit.measure.manifest import ManifestError, read_plan

    try:
        plan = read_plan(path)
    except ManifestError as exc:
        raise ConfigError(f"config {key}: {exc}") from None
    if plan.edges is not None:
        _inside(plan.edges, case, f"{key} ({path}) measurement.edges", plane)


def _manifest_photo_size(path, key) -> tuple[float, float]:
    """The largest photo width and height (mm) a manifest lists (its other checks come with the plan)."""
    from capfit.csv_rows import read_rows
    from capfit.measure.manifest import REQUIRED_COLUMNS, ManifestError

    try:
        rows = read_rows(path, REQUIRED_COLUMNS, "manifest", ManifestError, extra_ok=True)
        return tuple(max(float(rec[c]) for _, rec in rows) for c in ("width", "height"))
    except (ManifestError, ValueError) as exc:
        raise ConfigError(f"config {key}: {exc}") from None


#: an FE mesh more than this many times the photos' size cannot resolve their map
MESH_OVER_PHOTO = 2.0


def _mesh_resolves_photos(case, photo, role, key) -> None:
    """Refuse an FE mesh much coarser than the photos: its map cannot resolve the measured one (the
    bushing on a 5 mm mesh, one element across each column, fitted 1 mm photos 6 times worse than
    their specimens repeat).  A mesh up to MESH_OVER_PHOTO times the photos passes (a quick coarse
    check; the map misfit warning of calibration.yaml says when it does not fit)."""
    size = case.mesh.size
    if size > MESH_OVER_PHOTO * max(photo):
        raise ConfigError(f"config {role}.fe_case: its mesh.size {size:g} mm ({case.source}) is more than "
                          f"{MESH_OVER_PHOTO:g} times the photos ({photo[0]:g} x {photo[1]:g} mm, {key}): the FE map "
                          f"cannot resolve the measured one; give a mesh.size of at most {max(photo):g} mm (the "
                          "search runs on twice it)")


def _demo_grid_fits(demo, m, key):
    """The virtual experiment's photo grid (capfit.synth's own), less the edge exclusion the
    measurement will apply, must hold the map's polynomial (the fit's own test, supported_order):
    refused here, not after the truth run and the synthesis."""
    from dataclasses import replace

    from capfit.measure.densitymap import edge_exclusion
    from capfit.measure.densitymap_poly import supported_order
    from capfit.measure.manifest import Plan
    from capfit.synth import demo_experiment

    exclude, order = m["exclude"], int(m["order"])
    grid = demo_experiment(demo, exclude, theoretical_density=1.0).grid
    try:
        r, z = grid.centres()
    except ValueError as exc:
        raise ConfigError(f"config {key}.demo: {exc} (demo.photo)") from None
    plan = Plan(theoretical_density=1.0, edges={"r": grid.r, "z": grid.z}, symmetry=tuple(demo.get("symmetry", ())),
                exclude_columns=int(exclude["columns"]), exclude_rows=int(exclude["rows"]))
    keep = ~edge_exclusion(r, z, plan)
    # what each axis's own exclusion leaves of its positions (together they may leave no photo at all)
    n_col = len(np.unique(r[~edge_exclusion(r, z, replace(plan, exclude_rows=0))]))
    n_row = len(np.unique(z[~edge_exclusion(r, z, replace(plan, exclude_columns=0))]))
    if supported_order(r[keep], z[keep], plan.tolerance, max_order=order) < order:
        raise ConfigError(
            f"config {key}.demo: the region r {list(grid.r)} x z {list(grid.z)} mm in photos of {grid.width:g} x "
            f"{grid.height:g} mm (demo.photo) holds {len(np.unique(r))} x {len(np.unique(z))} photos, {n_col} x {n_row} "
            f"after {key}.exclude {{columns: {exclude['columns']}, rows: {exclude['rows']}}}; a map of {key}.order "
            f"{order} needs {order + 1} positions along r and along z: smaller photos, a larger region, a lower "
            "order or less exclusion")


def _measurement(role, m, case, names, fixed, case_path, bounds=None):
    key = f"{role}.measurement"
    prismatic = getattr(case, "geometry", None) is not None
    if prismatic and "section" not in m:
        raise ConfigError(f"config {key}.section is required: {case.source} is a prismatic (3-D) part, so give "
                          "the measured plane {point: [x, y], direction: [dx, dy]} (mm)")
    if not prismatic and "section" in m:
        raise ConfigError(f"config {key}.section is for prismatic parts; {case.source} is axisymmetric "
                          "(its section is the (r, z) plane): remove it")
    plane = m.get("section")
    if ("manifest" in m) != ("plan" in m):
        given, lacking = ("manifest", "plan") if "manifest" in m else ("plan", "manifest")
        raise ConfigError(f"config {key}.{given} needs {key}.{lacking} (real micrographs: the manifest CSV "
                          "and the plan YAML registering each specimen onto the section)")
    if "manifest" in m:
        for k in ("manifest", "plan"):
            _exists(m[k], f"{key}.{k}")
        _plan_inside(m["plan"], f"{key}.plan", case, plane)
        _mesh_resolves_photos(case, _manifest_photo_size(m["manifest"], f"{key}.manifest"), role,
                              f"{key}.manifest ({m['manifest']})")
        return
    demo = m.get("demo")
    if demo is None:
        raise ConfigError(f"config {key}: give manifest + plan (real micrographs) or demo (a virtual experiment)")
    _inside(demo["region"], case, f"{key}.demo.region", plane)
    _demo_grid_fits(demo, m, key)
    _mesh_resolves_photos(case, tuple(float(v) for v in demo["photo"]), role, f"{key}.demo.photo")
    if ("truth" in demo) == ("truth_parameters" in demo):
        raise ConfigError(f"config {key}.demo: give exactly one of truth (a file) and "
                          "truth_parameters (values the workflow runs the FE case at); an overlay config "
                          "removes the earlier file's with a null, e.g. truth: null")
    if "truth" in demo:
        if "truth_mesh" in demo:
            raise ConfigError(f"config {key}.demo.truth_mesh goes with truth_parameters, not with a truth file")
        _exists(demo["truth"], f"{key}.demo.truth")
        return
    truth = {k: float(v) for k, v in demo["truth_parameters"].items()}
    missing = [n for n in names if n not in truth]
    if missing:
        raise ConfigError(f"config {key}.demo.truth_parameters lacks {', '.join(missing)} "
                          f"(every calibrated parameter needs a true value)")
    for n in names:
        lo, hi = (bounds or {}).get(n, (-np.inf, np.inf))
        if not lo <= truth[n] <= hi:
            raise ConfigError(f"config {key}.demo.truth_parameters.{n} = {truth[n]:g} lies outside the search's bounds "
                              f"calibration.parameters.{n} [{lo:g}, {hi:g}]: the calibration cannot reach it (widen the "
                              "bounds or move the truth)")
    _design_value(case, {**fixed, **truth}, f"{key}.demo.truth_parameters")
    size = demo.get("truth_mesh", 0.5 * case.mesh.size)
    _case(case_path, f"{key}.demo.truth_mesh = {size:g} mm", mesh_size=size)


def _virtual_lab_plans(cal, case):
    """The virtual lab's test and press plans: with truth_parameters, instead of measured sheets."""
    demo = cal["measurement"].get("demo", {})
    for plan, measured, check in (("lab_test_plan", "lab_tests", _lab_tests),
                                  ("press_plan", "press_record", _press_record)):
        if plan not in demo:
            continue
        key = f"measurement.demo.{plan}"
        if cal.get(measured):
            raise ConfigError(f"config calibration.{key} and calibration.{measured} both give the {measured}: "
                              f"keep one (the plan measures them on the virtual lab's truth, the other is a "
                              f"measured sheet; an overlay drops an earlier file's with calibration.{measured}: null)")
        if "truth_parameters" not in demo:
            raise ConfigError(f"config calibration.{key} needs calibration.measurement.demo.truth_parameters "
                              "(the values its tests are measured at)")
        _exists(demo[plan], f"calibration.{key}")
        check(cal, case, demo[plan], key, require_values=False)


def _compare_at(cal, case, key):
    from solver.fe.case import STEP_STATE

    at = cal["compare"]["at"]
    have = ["final"] + [STEP_STATE[s] for s in case.steps]
    if at not in have:
        raise ConfigError(f"config calibration.compare.at = {at!r}: {key} ({case.source}) runs the steps "
                          f"{', '.join(case.steps)}, so the allowed values are {', '.join(have)}; add the step "
                          "to the case's steps (ejection needs die_top)")


def check_config(config: dict) -> None:
    """Refuse, before any work, a configuration the schema accepts but the workflow cannot run."""
    cal = config["calibration"]
    _method(cal)
    case = _case(cal["fe_case"], "calibration.fe_case", mesh_size=cal.get("mesh_size"))
    _compare_at(cal, case, "calibration.fe_case")
    _parameters(cal, case)
    if cal["method"] == "gauss_newton" and cal["mesh_check"]["enabled"]:
        c = cal["mesh_check"]["search_coarsening"]
        _case(cal["fe_case"], f"calibration.mesh_check.search_coarsening = {c:g}", mesh_size=case.mesh.size * c)
    if cal.get("lab_tests"):
        _lab_tests(cal, case, cal["lab_tests"], "lab_tests")
    if cal.get("press_record"):
        _press_record(cal, case, cal["press_record"], "press_record")
    _virtual_lab_plans(cal, case)
    fixed = {k: float(v) for k, v in cal.get("fixed", {}).items()}
    names = list(cal["parameters"])
    bounds = {n: (float(q["lower"]), float(q["upper"])) for n, q in cal["parameters"].items()}
    _measurement("calibration", cal["measurement"], case, names, fixed, cal["fe_case"], bounds)
    if "verification" in config:
        v = config["verification"]
        vcase = _case(v["fe_case"], "verification.fe_case", mesh_size=v.get("mesh_size"))
        _compare_at(cal, vcase, "verification.fe_case")
        _measurement("verification", v["measurement"], vcase, names, fixed, v["fe_case"])
        extra = [k for k in ("lab_test_plan", "press_plan") if k in v["measurement"].get("demo", {})]
        if extra:
            raise ConfigError(f"config verification.measurement.demo.{extra[0]}: the verification compares maps "
                              "only; a virtual lab's tests and press record belong to calibration.measurement.demo")
    for k, path in (config.get("material_tests") or {}).items():
        if k in ("bars", "strength", "isostatic", "closed_die"):
            _exists(path, f"material_tests.{k}")
