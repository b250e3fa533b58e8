"""The one atomic writer (solver.atomic_io) and the one JSON sanitiser (capfit.workflow_io.to_builtins)."""
import json
import math
import os
import stat

import numpy as np
import pytest

from capfit.workflow_io import to_builtins, write_json
from solver.atomic_io import save_figure
from solver import atomic_io
from solver.atomic_io import atomic_output, write_text_atomic


@pytest.fixture
def umask():
    """Set the process umask for one test, restoring the old one afterwards."""
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_text_written_exactly_into_a_new_folder(tmp_path):
    out = tmp_path / "new" / "sub" / "a.csv"
    write_text_atomic(out, "x,y\r\n1,2\n")
    assert out.read_bytes() == b"x,y\r\n1,2\n"               # newlines as given, no translation
    assert [p.name for p in out.parent.iterdir()] == ["a.csv"]


def test_temporary_file_is_hidden_beside_the_target_and_renamed(tmp_path):
    out = tmp_path / "mesh.vtu"
    with atomic_output(out) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path)         # same folder: the rename is atomic
        assert os.path.basename(tmp).startswith(".mesh.vtu.") and tmp.endswith(".vtu")
        assert not out.exists()
        with open(tmp, "w") as fh:
            fh.write("data")
        inode = os.stat(tmp).st_ino
    assert os.stat(out).st_ino == inode                       # renamed, not copied
    assert out.read_text() == "data" and [p.name for p in tmp_path.iterdir()] == ["mesh.vtu"]
    with atomic_output(out, suffix=".tmp") as tmp:
        assert tmp.endswith(".tmp")


@pytest.mark.parametrize("existed", [True, False])
def test_an_error_leaves_the_target_as_it_was_and_no_temporary(tmp_path, existed):
    out = tmp_path / "result.nc"
    if existed:
        out.write_text("old")
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic_output(out) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("writer failed")
    assert [p.name for p in tmp_path.iterdir()] == (["result.nc"] if existed else [])
    if existed:
        assert out.read_text() == "old"


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_permissions_are_those_of_a_new_file_under_the_umask(tmp_path, umask, mask):
    umask(mask)
    with open(tmp_path / "plain.txt", "w"):
        pass
    write_text_atomic(tmp_path / "atomic.txt", "x")
    with atomic_output(tmp_path / "filled.png"):
        pass                                                  # a writer that leaves the file as created
    assert mode(tmp_path / "atomic.txt") == mode(tmp_path / "plain.txt") == 0o666 & ~mask
    assert mode(tmp_path / "filled.png") == 0o666 & ~mask


def test_a_taken_temporary_name_is_never_reused(tmp_path, monkeypatch):
    out = tmp_path / "a.txt"
    taken = tmp_path / ".a.txt.0000.txt"
    taken.write_text("someone else's")
    names = iter(["0000", "0001"])
    monkeypatch.setattr(atomic_io.secrets, "token_hex", lambda n: next(names))
    with atomic_output(out) as tmp:
        assert tmp == str(tmp_path / ".a.txt.0001.txt")
    assert taken.read_text() == "someone else's"


def test_a_figure_is_saved_in_its_extension_s_format_or_not_at_all(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    save_figure(fig, tmp_path / "line.png", dpi=50)
    assert (tmp_path / "line.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(TypeError):
        save_figure(fig, tmp_path / "broken.png", dpi=50, no_such_option=1)
    plt.close(fig)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line.png"]


def test_to_builtins_makes_plain_python():
    src = {"a": np.float32(0.5), 3: (np.int64(2), np.bool_(True)), "m": np.arange(4.0).reshape(2, 2),
           "s": np.str_("x"), "n": None, "nested": [{"k": np.array([1, 2])}]}
    out = to_builtins(src, nonfinite_to_none=True)
    assert out == {"a": 0.5, "3": [2, True], "m": [[0.0, 1.0], [2.0, 3.0]], "s": "x", "n": None,
                   "nested": [{"k": [1, 2]}]}
    assert type(out["a"]) is float and type(out["3"][0]) is int and type(out["3"][1]) is bool
    assert type(out["s"]) is str and type(out["nested"][0]["k"][0]) is int


def test_nan_policy_is_explicit():
    src = {"r": float("nan"), "v": np.array([1.0, np.inf, -np.inf]), "c": np.float64("nan")}
    strict = to_builtins(src, nonfinite_to_none=True)
    assert strict == {"r": None, "v": [1.0, None, None], "c": None}
    json.dumps(strict, allow_nan=False)                       # strict JSON now
    kept = to_builtins(src, nonfinite_to_none=False)
    assert math.isnan(kept["r"]) and math.isnan(kept["c"]) and kept["v"][1:] == [math.inf, -math.inf]
    with pytest.raises(TypeError):
        to_builtins(src)                                      # no default policy


def test_unsupported_values_are_refused_by_type():
    with pytest.raises(ValueError, match="type set cannot be stored"):
        to_builtins({"a": {1, 2}}, nonfinite_to_none=True)


def test_write_json_refuses_nan_and_writes_nothing(tmp_path):
    out = tmp_path / "state.json"
    with pytest.raises(ValueError):
        write_json(out, {"x": float("nan")})
    assert list(tmp_path.iterdir()) == []
    write_json(out, to_builtins({"x": np.float64("nan"), "y": np.int32(1)}, nonfinite_to_none=True))
    assert json.loads(out.read_text()) == {"x": None, "y": 1}


def test_sha256_of_files_and_of_one_file(tmp_path):
    import hashlib

    from solver.atomic_io import sha256_of

    digests = []
    for where in ("one", "two"):
        (tmp_path / where / "sub").mkdir(parents=True)
        (tmp_path / where / "a.txt").write_bytes(b"first\n")
        (tmp_path / where / "sub" / "b.bin").write_bytes(bytes(range(256)) * 5000)   # > one 1 MiB block
        root = tmp_path / where
        digests.append(sha256_of([root / "a.txt", root / "sub" / "b.bin"], root))
    expected = hashlib.sha256(b"a.txt\0first\n" + b"sub/b.bin\0" + bytes(range(256)) * 5000).hexdigest()
    assert digests == [expected, expected]          # names relative to root: the checkout's place is not hashed
    one = tmp_path / "one" / "sub" / "b.bin"
    assert sha256_of([one], names=False) == hashlib.sha256(one.read_bytes()).hexdigest()   # as sha256sum


def test_csv_numbers_are_plain_decimals():
    """A CSV cell is read as a spreadsheet writes numbers: Python's own literals ("1_5" is 15 to
    float()) and non-ASCII digits are refused with the file, line and column."""
    from capfit.csv_rows import number

    class Bad(ValueError):
        pass

    for cell, value in (("1.5", 1.5), ("-2", -2.0), ("3e-3", 0.003), (".5", 0.5), ("5.", 5.0)):
        assert number({"c": cell}, "c", "f.csv, line 2", Bad, lo=-10) == value
    for cell in ("1_5", "\u0661\u0662", "0x10", "1e5x", "1,5"):
        with pytest.raises(Bad, match=r"f\.csv, line 2, column c: .* is not a number"):
            number({"c": cell}, "c", "f.csv, line 2", Bad, lo=-10)
    with pytest.raises(Bad, match=r"column c: nan outside"):
        number({"c": "nan"}, "c", "f.csv, line 2", Bad, lo=-10)
