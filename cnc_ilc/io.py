"""Writing outputs: atomically (a temporary file, then a rename), never over an input, and with the
permissions any other program's output gets (0666 less the umask: 0644 under umask 022).

Every file cncilc writes — programs, traces, configs, reports, plots — goes through
:func:`atomic_output`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from pathlib import Path

from .errors import OutputError

_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    """The process umask (read by setting and restoring it: POSIX has no other way)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | Path, protect: tuple[str | Path, ...] = (), suffix: str = ".tmp"):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``.

    Refuses to replace any file in ``protect`` (the inputs), and removes the temporary file if
    writing fails, so nothing half-written is left. The file gets mode 0666 & ~umask, as a file
    opened by ``open(path, "w")`` would (``mkstemp`` creates it 0600).

    Raises
    ------
    OutputError
        If ``path`` is one of the protected input files, or cannot be written.
    """
    p = Path(path)
    for q in protect:
        with contextlib.suppress(OSError):
            if p.exists() and Path(q).exists() and p.resolve() == Path(q).resolve():
                raise OutputError(f"{p}: refusing to overwrite an input file")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=str(p.parent))
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    try:
        yield tmp
        os.replace(tmp, p)
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def write_lines_atomic(path: str | Path, lines, protect: tuple[str | Path, ...] = (), check=None) -> Path:
    """Write an iterable of lines (newlines added) atomically, as :func:`write_atomic` does a text.

    ``check(tmp)``, if given, reads the complete temporary file before the rename; if it raises,
    nothing is written (the temporary file is removed) and the exception propagates.
    """
    with atomic_output(path, protect) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            for ln in lines:
                fh.write(ln)
                fh.write("\n")
        if check is not None:
            check(tmp)
    return Path(path)


def write_atomic(path: str | Path, text: str, protect: tuple[str | Path, ...] = ()) -> Path:
    """Write text to path through a temp file and a rename; refuse to overwrite ``protect``.

    Raises
    ------
    OutputError
        If ``path`` is one of the protected input files, or cannot be written.
    """
    with atomic_output(path, protect) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return Path(path)
