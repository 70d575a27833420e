"""The paper's published results (its Tables III and IV) as data, for printing beside our own numbers.

Every entry is (Cov_ave %, Std as a fraction, Suc_ave %) exactly as printed in the paper's
Tables III and IV. Only four algorithms appear there; ``frontier``, ``random`` and any later
planner have no published numbers (:func:`paper_result` returns None for them).

The paper's obstacle maps are not published, so these numbers come from *different* maps than
our generated ``random:WxH:seed=S`` ones: they are a reference, not an expected value.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperResult:
    """One cell of the paper's tables."""

    cov: float  # Cov_ave, percent
    std: float  # Std of coverage, fraction (eq. 25)
    suc: float  # Suc_ave, percent

    def text(self) -> str:
        return f"{self.cov:.2f} / {self.std:.4f} / {self.suc:.2f}"


#: Algorithms with published numbers, in the paper's column order.
PAPER_ALGORITHMS: tuple[str, ...] = ("proposed", "bin", "dmpc", "arpso")

#: Decision time per robot per step reported by the paper (MATLAB, 2.9 GHz), milliseconds.
PAPER_DECISION_MS: float = 6.7

#: Table III: 20x20 map, 45 steps, 60 targets; key = number of robots N.
TABLE3_SETUP = {"width": 20, "height": 20, "steps": 45, "targets": 60}
TABLE3: dict[int, dict[str, PaperResult]] = {
    2: {"proposed": PaperResult(78.32, 0.0392, 78.10), "bin": PaperResult(73.40, 0.0689, 70.65),
        "dmpc": PaperResult(71.87, 0.0739, 80.95), "arpso": PaperResult(73.65, 0.0596, 74.52)},
    3: {"proposed": PaperResult(93.03, 0.0291, 92.75), "bin": PaperResult(86.58, 0.0516, 83.28),
        "dmpc": PaperResult(82.49, 0.0546, 79.20), "arpso": PaperResult(85.76, 0.0550, 85.95)},
    4: {"proposed": PaperResult(98.04, 0.0168, 97.45), "bin": PaperResult(93.52, 0.0462, 89.38),
        "dmpc": PaperResult(89.24, 0.0485, 87.01), "arpso": PaperResult(92.46, 0.0374, 93.51)},
    5: {"proposed": PaperResult(99.76, 0.0080, 99.50), "bin": PaperResult(96.51, 0.0316, 92.47),
        "dmpc": PaperResult(92.44, 0.0408, 92.48), "arpso": PaperResult(95.92, 0.0286, 95.89)},
}

#: Table IV: 4 robots, 50 targets; key = (W, H) (W columns, H rows), value = (steps, results).
TABLE4_SETUP = {"robots": 4, "targets": 50}
TABLE4: dict[tuple[int, int], tuple[int, dict[str, PaperResult]]] = {
    (20, 20): (45, {"proposed": PaperResult(98.54, 0.0139, 97.48), "bin": PaperResult(93.80, 0.0409, 92.56),
                    "dmpc": PaperResult(88.94, 0.0478, 87.24), "arpso": PaperResult(92.36, 0.0311, 93.17)}),
    (40, 20): (90, {"proposed": PaperResult(97.79, 0.0180, 97.44), "bin": PaperResult(92.55, 0.0530, 92.64),
                    "dmpc": PaperResult(93.14, 0.0373, 93.88), "arpso": PaperResult(90.81, 0.0376, 91.45)}),
    (40, 30): (135, {"proposed": PaperResult(98.32, 0.0108, 98.44), "bin": PaperResult(93.13, 0.0340, 92.80),
                     "dmpc": PaperResult(95.36, 0.0274, 95.08), "arpso": PaperResult(89.15, 0.0536, 89.98)}),
    (40, 40): (180, {"proposed": PaperResult(98.51, 0.0101, 98.84), "bin": PaperResult(91.27, 0.0468, 91.60),
                     "dmpc": PaperResult(95.49, 0.0223, 95.84), "arpso": PaperResult(88.40, 0.0478, 89.62)}),
}


def paper_result(table: int, key: int | tuple[int, int], algorithm: str) -> PaperResult | None:
    """The published (Cov, Std, Suc) for Table III (key = N) or IV (key = (W, H)), or None."""
    if table == 3:
        return TABLE3.get(int(key), {}).get(algorithm)  # type: ignore[arg-type]
    if table == 4:
        entry = TABLE4.get(tuple(key))  # type: ignore[arg-type]
        return entry[1].get(algorithm) if entry else None
    return None


__all__ = ["PAPER_ALGORITHMS", "PAPER_DECISION_MS", "PaperResult", "TABLE3", "TABLE3_SETUP", "TABLE4",
           "TABLE4_SETUP", "paper_result"]
