"""The first page of ``snakemake --report``: a finished run's calibrated parameters with their
intervals, what the data determine and what they do not, the measured and simulated maps, the
search and the verification.  The Jinja2 template (workflow/report/first_page.rst) is rendered
with the run's calibration.yaml and verification.yaml and the figures embedded; Snakemake then
publishes the result as the report's workflow description."""
from __future__ import annotations

import base64
import textwrap
from pathlib import Path

import jinja2


def significant(x, digits: int = 3, sign: str = "") -> str:
    """A number to `digits` significant digits, trailing zeros kept (a bound 0.01 shows as 0.0100,
    as precise as the estimate beside it); a missing one as 'n/a'."""
    if x is None:
        return "n/a"
    text = f"{x:{sign}#.{digits}g}"
    return text[:-1] if text.endswith(".") else text.replace(".e", "e")


def signed(x, digits: int = 3) -> str:
    """As `significant`, with its sign: a bias or a residual."""
    return significant(x, digits, "+")


def png_data_uri(path: Path, indent: int = 3) -> str:
    """The PNG as a data URI over indented lines: the report is one self-contained file, and docutils
    refuses lines longer than 10,000 characters but joins the lines of an image's URI."""
    uri = "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return ("\n" + " " * indent).join(textwrap.wrap(uri, 76))


def render(template: str, calibration: dict, verification: dict | None, figures: dict[str, Path],
           calibration_file: str) -> str:
    """The page's reStructuredText.  It is wrapped in a Jinja2 raw block because Snakemake renders
    the workflow description as a template once more: text from the results (reasons, advice)
    must reach the page as written."""
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = significant
    env.filters["signed"] = signed
    page = env.from_string(template).render(
        cal=calibration, ver=verification, calibration_file=calibration_file,
        figures={name: png_data_uri(path) for name, path in figures.items()})
    return "{% raw %}\n" + page + "\n{% endraw %}\n"
