"""PDF writer: :func:`to_pdf`, a vector PDF, 1 mm = 72/25.4 pt, filled rectangles (``re f``) and
Helvetica text, several pages in one file, ``/PrintScaling /None`` so viewers don't shrink it to fit."""

from __future__ import annotations

import zlib
from collections.abc import Sequence

from robosight.errors import InputError
from robosight.markers.printing.metrics import ascii_text, fmt_number, text_width_mm
from robosight.markers.printing.sheet import PT_PER_MM, Sheet


def _pdf_string(text: str) -> str:
    return "(" + ascii_text(text).replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)") + ")"


def _pdf_content(sheet: Sheet) -> bytes:
    k, page_h = PT_PER_MM, sheet.height_mm * PT_PER_MM
    ops: list[str] = ["0 g"]
    # y flips here: PDF user space has its origin at the bottom-left, y up
    ops.extend(f"{fmt_number(r.x_mm * k)} {fmt_number(page_h - (r.y_mm + r.h_mm) * k)} {fmt_number(r.w_mm * k)} {fmt_number(r.h_mm * k)} re"
               for r in sheet.rects)
    if sheet.rects:
        ops.append("f")
    for ln in sheet.lines:
        dash = " ".join(fmt_number(d * k) for d in ln.dash_mm)
        ops.append(f"{fmt_number(min(max(ln.gray, 0.0), 1.0))} G {fmt_number(ln.width_mm * k)} w [{dash}] 0 d "
                   f"{fmt_number(ln.x0_mm * k)} {fmt_number(page_h - ln.y0_mm * k)} m {fmt_number(ln.x1_mm * k)} {fmt_number(page_h - ln.y1_mm * k)} l S")
    for t in sheet.texts:
        width = text_width_mm(t.text, t.size_mm)
        x = t.x_mm - {"start": 0.0, "middle": width / 2, "end": width}[t.anchor]
        ops.append(f"BT /F1 {fmt_number(t.size_mm * k)} Tf {fmt_number(x * k)} {fmt_number(page_h - t.y_mm * k)} Td "
                   f"{_pdf_string(t.text)} Tj ET")
    return ("\n".join(ops) + "\n").encode("latin-1")


def to_pdf(sheets: Sheet | Sequence[Sheet]) -> bytes:
    """A vector PDF with one page per sheet: MediaBox = page size in points (mm * 72 / 25.4), black
    rectangles as ``re f``, text in the standard Helvetica font, Flate-compressed content streams, a
    classic cross-reference table. The catalog asks viewers not to scale when printing."""
    pages = [sheets] if isinstance(sheets, Sheet) else list(sheets)
    if not pages or not all(isinstance(s, Sheet) for s in pages):
        raise InputError("to_pdf needs one Sheet or a non-empty sequence of Sheets")
    n = len(pages)
    # object numbers: 1 catalog, 2 page tree, 3 font, then (page, content) per sheet
    page_nums = [4 + 2 * i for i in range(n)]
    objects: list[bytes] = [
        b"<< /Type /Catalog /Pages 2 0 R /ViewerPreferences << /PrintScaling /None >> >>",
        f"<< /Type /Pages /Kids [{' '.join(f'{p} 0 R' for p in page_nums)}] /Count {n} >>".encode(),
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
    ]
    for s, pnum in zip(pages, page_nums):
        objects.append(f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {fmt_number(s.width_mm * PT_PER_MM)} "
                       f"{fmt_number(s.height_mm * PT_PER_MM)}] /Resources << /Font << /F1 3 0 R >> >> "
                       f"/Contents {pnum + 1} 0 R >>".encode())
        data = zlib.compress(_pdf_content(s), 9)
        objects.append(f"<< /Length {len(data)} /Filter /FlateDecode >>\nstream\n".encode() + data
                       + b"\nendstream")
    out = bytearray(b"%PDF-1.6\n%\xe2\xe3\xcf\xd3\n")
    offsets: list[int] = []
    for i, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    return bytes(out)
