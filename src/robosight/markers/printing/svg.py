"""SVG writer: :func:`to_svg`, ``width="210mm" height="297mm"`` with a viewBox in mm, so 1 user unit
= 1 mm."""

from __future__ import annotations

from robosight.markers.printing.metrics import ascii_text, fmt_number
from robosight.markers.printing.sheet import Sheet


def _xml(text: str) -> str:
    return ascii_text(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def to_svg(sheet: Sheet) -> str:
    """The sheet as an SVG document whose user unit is 1 mm (``width="210mm"`` ... ``viewBox="0 0 210
    297"``), so printing at 100 % gives exact sizes. One page; write one file per sheet."""
    w, h = fmt_number(sheet.width_mm), fmt_number(sheet.height_mm)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}mm" height="{h}mm" '
        f'viewBox="0 0 {w} {h}">',
        f'<rect x="0" y="0" width="{w}" height="{h}" fill="#ffffff"/>',
        '<g fill="#000000" stroke="none" shape-rendering="crispEdges">',
    ]
    group: str | None = None
    for r in sheet.rects:
        if r.group != group:
            if group is not None:
                out.append("</g>")
            group = r.group
            out.append(f'<g id="{_xml(group)}">' if group else "<g>")
        out.append(f'<rect x="{fmt_number(r.x_mm)}" y="{fmt_number(r.y_mm)}" width="{fmt_number(r.w_mm)}" height="{fmt_number(r.h_mm)}"/>')
    if group is not None:
        out.append("</g>")
    out.append("</g>")
    out.append('<g fill="none" stroke-linecap="butt">')
    for ln in sheet.lines:
        level = int(round(255 * min(max(ln.gray, 0.0), 1.0)))
        dash = f' stroke-dasharray="{" ".join(fmt_number(d) for d in ln.dash_mm)}"' if ln.dash_mm else ""
        out.append(f'<line x1="{fmt_number(ln.x0_mm)}" y1="{fmt_number(ln.y0_mm)}" x2="{fmt_number(ln.x1_mm)}" y2="{fmt_number(ln.y1_mm)}" '
                   f'stroke="#{level:02x}{level:02x}{level:02x}" stroke-width="{fmt_number(ln.width_mm)}"{dash}/>')
    out.append("</g>")
    out.append('<g fill="#000000" font-family="Helvetica, Arial, sans-serif">')
    for t in sheet.texts:
        out.append(f'<text x="{fmt_number(t.x_mm)}" y="{fmt_number(t.y_mm)}" font-size="{fmt_number(t.size_mm)}" '
                   f'text-anchor="{t.anchor}">{_xml(t.text)}</text>')
    out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"
