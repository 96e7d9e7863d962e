"""The noise floor: the part of a run's contour error that does not repeat from one run to the next.

Learning removes what repeats. What a run adds of its own (encoder noise, the drives' non-repeating
disturbance, the counts they flip) stays, so a learned program's ε RMS cannot fall below it. Two runs
of one program, a and b, measure it: their errors ε_a, ε_b at the same desired samples share the
repeating part, so

    floor² = mean((ε_a − ε_b)²) / 2

per figure (ε_p and ε_o), and the part of a later run's RMS that learning can still remove is

    repeatable = sqrt(max(RMS² − floor², 0)).

The floor's own uncertainty comes from batch means: the squared differences are cut into batches of
:data:`BATCH` samples (0.4 s at bc5's 2 ms, far longer than the noise's correlation: 3 ms for its
50 Hz disturbance, 0.13 s for the slowest position loop), and the standard error of floor² is the
standard deviation of the batch means over √(batches), halved as floor² is. A run is *at the noise
floor* when RMS² − floor² is within two of those standard errors, for ε_p and ε_o both: what is left
above the floor cannot then be told from the floor's own scatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: samples per batch of the floor's standard error
BATCH = 200
#: standard errors of floor² within which a run is at the floor
AT_FLOOR_SE = 2.0


@dataclass(frozen=True)
class FloorPart:
    """One contour's share of a floor measurement: the squared differences of the two runs' errors,
    summed per batch (µm² for ε_p, rad² for ε_o), and the samples in each batch."""

    n: np.ndarray          # (B,) samples per batch
    dp2: np.ndarray        # (B,) Σ (ε_p,a − ε_p,b)², µm²
    do2: np.ndarray        # (B,) Σ (ε_o,a − ε_o,b)², rad²


def floor_part(ep_a_um: np.ndarray, ep_b_um: np.ndarray, eo_a: np.ndarray, eo_b: np.ndarray) -> FloorPart:
    """The :class:`FloorPart` of one contour from two runs' errors at its desired samples (K,)."""
    dp2 = (np.asarray(ep_a_um) - np.asarray(ep_b_um)) ** 2
    do2 = (np.asarray(eo_a) - np.asarray(eo_b)) ** 2
    edges = np.arange(0, len(dp2), BATCH)
    return FloorPart(np.diff(np.append(edges, len(dp2))), np.add.reduceat(dp2, edges) if len(dp2) else dp2,
                     np.add.reduceat(do2, edges) if len(do2) else do2)


def runs_part(a, b) -> FloorPart:
    """The :class:`FloorPart` of two :class:`~cnc_ilc.contour.measure.ContourRun` of one contour (their errors at
    the desired samples both have)."""
    K = min(a.n_des, b.n_des)
    return floor_part(a.err.eps_p[:K] * 1e3, b.err.eps_p[:K] * 1e3, a.err.eps_o[:K], b.err.eps_o[:K])


@dataclass(frozen=True)
class NoiseFloor:
    """The non-repeating floor of a program's runs, and its standard error.

    Attributes
    ----------
    eps_p_um, eps_p_se_um : float, µm
        ε_p's floor (RMS of one run's non-repeating part) and its standard error.
    eps_o_rad, eps_o_se_rad : float, rad
        The same for ε_o.
    samples : int
        Desired samples compared.
    source : str
        How it was measured ("a second run of iteration 0", "logs A and B").
    """

    eps_p_um: float
    eps_p_se_um: float
    eps_o_rad: float
    eps_o_se_rad: float
    samples: int
    source: str = ""

    @classmethod
    def from_parts(cls, parts: list[FloorPart], source: str = "") -> NoiseFloor:
        """Combine the contours' parts (batches of every contour together)."""
        n = np.concatenate([p.n for p in parts]) if parts else np.zeros(0)
        dp2 = np.concatenate([p.dp2 for p in parts]) if parts else np.zeros(0)
        do2 = np.concatenate([p.do2 for p in parts]) if parts else np.zeros(0)
        N = int(n.sum())
        if N == 0:
            return cls(0.0, 0.0, 0.0, 0.0, 0, source)
        fp2, fo2 = dp2.sum() / N / 2.0, do2.sum() / N / 2.0
        sep2, seo2 = _se_of_mean_square(dp2, n) / 2.0, _se_of_mean_square(do2, n) / 2.0
        return cls(math.sqrt(fp2), _se_of_root(fp2, sep2), math.sqrt(fo2), _se_of_root(fo2, seo2), N, source)

    @property
    def se2(self) -> tuple[float, float]:
        """Standard errors of floor² for ε_p (µm²) and ε_o (rad²)."""
        return 2.0 * self.eps_p_um * self.eps_p_se_um, 2.0 * self.eps_o_rad * self.eps_o_se_rad

    def repeatable(self, eps_p_rms_um: float, eps_o_rms_rad: float) -> tuple[float, float]:
        """The repeatable parts (µm, rad) of a run's ε_p and ε_o RMS: sqrt(max(RMS² − floor², 0))."""
        return (math.sqrt(max(eps_p_rms_um**2 - self.eps_p_um**2, 0.0)),
                math.sqrt(max(eps_o_rms_rad**2 - self.eps_o_rad**2, 0.0)))

    def at_floor(self, eps_p_rms_um: float, eps_o_rms_rad: float) -> bool:
        """Whether both RMS figures are within :data:`AT_FLOOR_SE` standard errors of floor² of it."""
        if self.samples == 0 or self.eps_p_um == 0.0:
            return False
        sp, so = self.se2
        return (eps_p_rms_um**2 - self.eps_p_um**2 <= AT_FLOOR_SE * sp
                and eps_o_rms_rad**2 - self.eps_o_rad**2 <= AT_FLOOR_SE * so)

    def text(self) -> str:
        """One line: the floor, its standard errors and how it was measured."""
        return (f"noise floor ({self.source}): eps_p {self.eps_p_um:.4f} ± {self.eps_p_se_um:.4f} um, "
                f"eps_o {self.eps_o_rad:.3e} ± {self.eps_o_se_rad:.1e} rad (± one standard error)")

    def to_dict(self) -> dict:
        return {"eps_p_floor_um": self.eps_p_um, "eps_p_floor_se_um": self.eps_p_se_um,
                "eps_o_floor_rad": self.eps_o_rad, "eps_o_floor_se_rad": self.eps_o_se_rad,
                "samples": self.samples, "source": self.source}


def _se_of_mean_square(s: np.ndarray, n: np.ndarray) -> float:
    """Standard error of Σs/Σn from batch sums s (B,) of n (B,) samples: batch means' scatter / √B."""
    full = n >= BATCH // 2                   # a contour's short last batch is kept in the mean only
    if full.sum() < 2:
        return 0.0
    m = s[full] / n[full]
    return float(np.std(m, ddof=1) / math.sqrt(full.sum()))


def _se_of_root(x2: float, se2: float) -> float:
    """Standard error of sqrt(x²) from that of x² (first order)."""
    return se2 / (2.0 * math.sqrt(x2)) if x2 > 0 else 0.0


def floor_of_runs(runs_a, runs_b, source: str = "") -> NoiseFloor:
    """The floor from two lists of :class:`~cnc_ilc.contour.measure.ContourRun` of one program, contour by contour."""
    return NoiseFloor.from_parts([runs_part(a, b) for a, b in zip(runs_a, runs_b, strict=True)], source)


#: no floor measured (noise off): every RMS is repeatable
NO_FLOOR = NoiseFloor(0.0, 0.0, 0.0, 0.0, 0)
