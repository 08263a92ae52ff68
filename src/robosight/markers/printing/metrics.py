"""Helvetica text metrics, and how numbers are printed: in labels (:func:`fmt_mm`) and in the
files the writers produce (:func:`fmt_number`)."""

from __future__ import annotations

# ----- text metrics ---------------------------------------------------------------------------------
# Helvetica advance widths (1/1000 em) for ASCII 32..126, from Adobe's Helvetica AFM.
_HELVETICA_WIDTHS = (
    278, 278, 355, 556, 556, 889, 667, 191, 333, 333, 389, 584, 278, 333, 278, 278,
    556, 556, 556, 556, 556, 556, 556, 556, 556, 556, 278, 278, 584, 584, 584, 556,
    1015, 667, 667, 722, 722, 667, 611, 778, 722, 278, 500, 667, 556, 833, 722, 778,
    667, 778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 278, 278, 278, 469, 556,
    333, 556, 556, 500, 556, 556, 278, 556, 556, 222, 222, 500, 222, 833, 556, 556,
    556, 556, 333, 500, 278, 556, 500, 722, 500, 500, 500, 334, 260, 334, 584,
)  # fmt: skip
CAP_HEIGHT_EM = 0.718


def ascii_text(text: str) -> str:
    return "".join(c if 32 <= ord(c) <= 126 else "?" for c in text)


def text_width_mm(text: str, size_mm: float) -> float:
    """Width of ``text`` set in Helvetica at ``size_mm``."""
    return sum(_HELVETICA_WIDTHS[ord(c) - 32] for c in ascii_text(text)) * size_mm / 1000.0


def fmt_mm(x: float) -> str:
    s = f"{x:.2f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


# ----- numbers in the written files ----------------------------------------------------------------
def fmt_number(x: float) -> str:
    s = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s
