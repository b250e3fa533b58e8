"""Atomic file output: write a temporary file beside the target, then rename it over the target.

A reader, or a rerun after a crash, finds the old file or the complete new one, never half of
one.  The temporary file lives in the target's folder so that the rename stays on one file
system (atomic), and it is created the way ``open(path, "w")`` creates a file, so the output
gets the permissions of any new file under the umask (``tempfile.mkstemp`` would give 0600).
Also the one content hash of files (``sha256_of``) that run keys and stored meshes use.
"""
from __future__ import annotations

import hashlib
import os
import secrets
from contextlib import contextmanager
from pathlib import Path


def _create_beside(path: Path, suffix: str) -> str:
    """Create a new empty file with a fresh hidden name in ``path``'s folder; its name."""
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{suffix}")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return str(tmp)


@contextmanager
def atomic_output(path, suffix: str | None = None):
    """Yield a temporary file name beside ``path`` for a writer to fill; rename it to ``path``
    when the block ends normally, delete it (leaving ``path`` as it was) when the block raises.

    The name ends in ``suffix``, by default ``path``'s own, for writers that choose the format
    by extension (meshio, matplotlib, imageio, pandas' compression).  Missing parent folders
    are created.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_beside(path, path.suffix if suffix is None else suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, newlines as given (no translation)."""
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        fh.write(text)


def save_figure(fig, path, close: bool = False, **options) -> None:
    """``fig.savefig(path, **options)`` (a matplotlib figure) atomically: the format follows
    ``path``'s extension, as the temporary file has it too, unless ``options`` give one.
    ``close``: the figure is closed afterwards (pyplot), whether or not saving succeeded."""
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, **options)
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)


def sha256_of(paths, root=None, names: bool = True) -> str:
    """SHA-256 (hex) of the files' contents, in order, each preceded by its name (relative to
    ``root`` if given, so that keys do not depend on where the checkout lies) unless ``names`` is
    False; ``sha256_of([path], names=False)`` is what ``sha256sum path`` prints."""
    h = hashlib.sha256()
    for p in paths:
        if names:
            h.update(str(Path(p).relative_to(root) if root else p).encode() + b"\0")
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()
