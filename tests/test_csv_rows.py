"""The small measurement CSVs (press records, lab sheets, photo manifests) as spreadsheets and lab
scripts write them: quoted cells, comments, blank and empty rows, other delimiters, other
encodings, decimal commas.  Read the same as the plain file, or refused naming file and line."""
from __future__ import annotations

import pytest

from capfit.csv_rows import number, read_rows
from capfit.measure.manifest import ManifestError, Plan, read_manifest

COLUMNS = ("punch", "displacement_mm", "force_kN")
PLAIN = "punch,displacement_mm,force_kN\nupper_0,3.0,30.8\nupper_0,4.5,61.2\n"


class SheetError(ValueError):
    pass


def rows(tmp_path, text, encoding="utf-8", **kw):
    path = tmp_path / "sheet.csv"
    path.write_bytes(text.encode(encoding))
    return read_rows(path, COLUMNS, "press record", SheetError, **kw)


@pytest.mark.parametrize("text", [
    '"punch","displacement_mm","force_kN"\n"upper_0","3.0","30.8"\nupper_0,4.5,61.2\n',     # quoted cells
    "# press 2, 2026-12-01\npunch,displacement_mm,force_kN\n\nupper_0,3.0,30.8\n# again\nupper_0,4.5,61.2\n,,\n",
    "punch , displacement_mm , force_kN\r\nupper_0 , 3.0 , 30.8\r\nupper_0,4.5,61.2\r\n",
])
def test_variants_read_as_the_plain_sheet(tmp_path, text):
    assert [rec for _, rec in rows(tmp_path, text)] == [rec for _, rec in rows(tmp_path, PLAIN)]


def test_line_numbers_are_the_files_own(tmp_path):
    got = rows(tmp_path, "# comment\npunch,displacement_mm,force_kN\n\nupper_0,3.0,30.8\n,,\nupper_0,4.5,61.2\n")
    assert [line for line, _ in got] == [4, 6]


@pytest.mark.parametrize("text, encoding, words", [
    ("punch;displacement_mm;force_kN\nupper_0;3,0;30,8\n", "utf-8", ["line 1", "semicolons", "comma-separated"]),
    ("punch\tdisplacement_mm\tforce_kN\nupper_0\t3.0\t30.8\n", "utf-8", ["line 1", "tabs"]),
    ("punch,displacement_mm,force_kN\nupper_0,3,0,30,8\n", "utf-8", ["line 2", "5 cells", "decimal commas"]),
    ("# Meßreihe 2\npunch,displacement_mm,force_kN\nupper_0,3.0,30.8\n", "latin-1", ["line 1", "not UTF-8", "save"]),
    ("Punch,displacement_mm,force_kN\nupper_0,3.0,30.8\n", "utf-8", ["missing column(s) punch", "the header reads Punch"]),
])
def test_other_formats_are_refused_saying_how_to_save_them(tmp_path, text, encoding, words):
    with pytest.raises(SheetError) as exc:
        rows(tmp_path, text, encoding)
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_a_quoted_decimal_comma_is_named_as_such(tmp_path):
    (line, rec), *_ = rows(tmp_path, 'punch,displacement_mm,force_kN\nupper_0,"3,0",30.8\n')
    with pytest.raises(SheetError, match=r"line 2, column displacement_mm: '3,0' is not a number \(a decimal comma"):
        number(rec, "displacement_mm", f"sheet.csv, line {line}", SheetError)


def test_manifest_lines_skip_comments_and_blank_lines(tmp_path):
    """The photo manifest reads as the other sheets: its messages name the file's own line."""
    path = tmp_path / "manifest.csv"
    path.write_text("# camera 2\nimage , specimen , x , y , width , height\n\nA_0.png,A,0.25,0.325,0.5,0.65\n"
                    "# next row\nA_1.png,A,x0.75,0.325,0.5,0.65\n")
    with pytest.raises(ManifestError, match=r"manifest.csv: line 6, column x: 'x0.75' is not a number"):
        read_manifest(path, Plan(theoretical_density=7.85), check_images=False)
    path.write_text("image,specimen,x,y,width,height\n\nA_0.png,A,0.25,0.325,0.5,0.65\nA_1.png,A,0.75,0.325,0.5,0.65\n,,,,,\n")
    table = read_manifest(path, Plan(theoretical_density=7.85), check_images=False)
    assert table["line"].tolist() == [3, 4] and table["x"].tolist() == [0.25, 0.75]
