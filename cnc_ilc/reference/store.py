"""The original program's contour references, built once for a whole ``compensate`` loop.

Every iteration measures its run against the original's references and learns from them; they
do not change from one iteration to the next, and rebuilding them was an eighth of a learning
pass on the hour-long program (55 contours of the saddle: 0.9 s in every iteration past the
first). Held in memory they would be the largest part of the loop's peak (1.2 MB a saddle lap,
260 MB for an hour), so each is written once to a file of its own in a temporary directory, and
read back when asked for; a worker process reads and writes the same directory.
"""

from __future__ import annotations

import pickle
import shutil
import tempfile
from pathlib import Path

from ..config import Config
from ..io import atomic_output
from ..machine.kinematics import Machine
from .feed import ContourRef, contour_reference


class ReferenceStore:
    """Contour references by contour index, as files in a temporary directory (``dir``).

    ``get`` builds a reference on its first request (:func:`~cnc_ilc.reference.feed.contour_reference`)
    and gives the one written then ever after, bit for bit the same arrays. The store is picklable
    (its directory's path), so the tasks of a learning pass carry it to the workers.
    """

    def __init__(self, dir: str | Path | None = None):
        self.dir = Path(dir) if dir is not None else Path(tempfile.mkdtemp(prefix="cncilc-refs-"))

    def _path(self, k: int) -> Path:
        return self.dir / f"{int(k)}.pickle"

    def get(self, job, cfg: Config, machine: Machine) -> ContourRef | None:
        """Contour ``job.k``'s reference (None if its tool tip does not move), built once."""
        p = self._path(job.k)
        try:
            with open(p, "rb") as fh:
                return pickle.load(fh)
        except FileNotFoundError:
            pass
        ref = contour_reference(job, job.k, cfg, machine)
        with atomic_output(p) as tmp, open(tmp, "wb") as fh:   # a reader never sees half of one
            pickle.dump(ref, fh, protocol=pickle.HIGHEST_PROTOCOL)
        return ref

    def close(self) -> None:
        """Remove the directory and every reference in it."""
        shutil.rmtree(self.dir, ignore_errors=True)
