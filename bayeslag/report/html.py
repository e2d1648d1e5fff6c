"""Shared bits of the Markdown/HTML reports (``bayeslag compare``, ``bayeslag reproduce``)."""

from __future__ import annotations

import html


def markdown_to_html(markdown: str, title: str) -> str:
    """A small self-contained HTML rendering of the report's Markdown.

    Tables, headings, images, paragraphs — no Markdown library needed.
    """
    out = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>"
           f"{html.escape(title)}</title><style>body{{font-family:sans-serif;margin:2em;"
           "max-width:75em}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px "
           "solid #ccc;padding:.2em .6em}}th{{background:#f4f4f4}}img{{max-width:100%}}"
           "</style></head><body>"]
    rows: list[list[str]] = []

    def flush() -> None:
        if rows:
            out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
                       + "</tr>")
            for r in rows[1:]:
                out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
            out.append("</table>")
            rows.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= {"-"} for c in cells):
                rows.append(cells)
            continue
        flush()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{html.escape(line[level:].strip())}</h{level}>")
        elif line.startswith("!["):
            label, path = line[2:].split("](", 1)
            out.append(f"<figure><img src='{html.escape(path[:-1])}' "
                       f"alt='{html.escape(label)}'><figcaption>{html.escape(label)}"
                       "</figcaption></figure>")
        elif line.strip():
            out.append(f"<p>{html.escape(line).replace('**', '')}</p>")
    flush()
    out.append("</body></html>")
    return "\n".join(out) + "\n"
