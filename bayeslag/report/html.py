"""The HTML pages of the Markdown reports (``bayeslag compare``, ``bayeslag reproduce``).

:func:`markdown_to_html` renders a report's Markdown with markdown-it-py (the CommonMark
preset plus GitHub's tables and strikethrough, raw HTML off) into one page with its own
stylesheet: bordered tables, images scaled to the page width, a readable sans-serif text
face. Images stay files next to the page (relative links, as in the Markdown), so the page
and its Markdown show the same figures from the same folder. :func:`write_report` writes both
files.
"""

from __future__ import annotations

import html
from pathlib import Path

from bayeslag._internal.jsonio import atomic_write_text

__all__ = ["STYLESHEET", "markdown_to_html", "write_report"]

#: The page's stylesheet (one string: every rule is kept).
STYLESHEET = """
:root { color-scheme: light; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Noto Sans",
       "DejaVu Sans", "Helvetica Neue", Arial, sans-serif;
       font-size: 16px; line-height: 1.5; color: #1f2328; background: #ffffff;
       max-width: 72em; margin: 0 auto; padding: 1.5em 2em; }
h1 { font-size: 1.75em; border-bottom: 1px solid #d0d7de; padding-bottom: .3em; }
h2 { font-size: 1.4em; border-bottom: 1px solid #d0d7de; padding-bottom: .2em;
     margin-top: 2em; }
h3 { font-size: 1.15em; margin-top: 1.5em; }
p, li { overflow-wrap: anywhere; }
table { border-collapse: collapse; margin: 1em 0; display: block; max-width: 100%;
        overflow-x: auto; font-size: .93em; }
th, td { border: 1px solid #8c959f; padding: .3em .65em; text-align: left;
         vertical-align: top; }
th { background: #eef1f4; font-weight: 600; }
tbody tr:nth-child(even) td { background: #f6f8fa; }
img { display: block; max-width: 100%; height: auto; margin: 1em 0;
      border: 1px solid #d0d7de; }
code { font-family: ui-monospace, "SFMono-Regular", "DejaVu Sans Mono", Menlo, Consolas,
       monospace; font-size: .88em; background: #eef1f4; padding: .1em .3em;
       border-radius: 3px; }
pre { background: #f6f8fa; padding: .8em 1em; overflow-x: auto; border-radius: 4px; }
pre code { background: none; padding: 0; }
blockquote { margin: 1em 0; padding: .5em 1em; border-left: .3em solid #d4a72c;
             background: #fff8c5; }
blockquote p { margin: .4em 0; }
"""


def _renderer():
    from markdown_it import MarkdownIt

    # CommonMark + GitHub's table and strikethrough rules; raw HTML is not passed through
    # (the reports write none, and a cell such as "< 5σ" must stay text)
    return MarkdownIt("commonmark", {"html": False}).enable(["table", "strikethrough"])


def markdown_to_html(markdown: str, title: str) -> str:
    r"""One HTML page of a report's Markdown.

    Parameters
    ----------
    markdown : str
        CommonMark with GitHub tables (``|`` inside a cell escaped as ``\|``, as
        :func:`bayeslag.report.markdown.table` writes it).
    title : str
        The page title (escaped).

    Returns
    -------
    str
        ``<!DOCTYPE html>`` page with :data:`STYLESHEET`; image links as in the Markdown.
    """
    if not isinstance(markdown, str):
        raise TypeError("markdown_to_html: markdown must be str, got "
                        f"{type(markdown).__name__}")
    body = _renderer().render(markdown)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(str(title))}</title>\n<style>{STYLESHEET}</style>\n"
            f"</head>\n<body>\n{body}</body>\n</html>\n")


def write_report(folder: str | Path, markdown: str, title: str, stem: str = "report"
                 ) -> tuple[Path, Path]:
    """Write ``<stem>.md`` and its page ``<stem>.html`` into ``folder`` (atomically).

    Returns the two paths.
    """
    folder = Path(folder)
    md_path, html_path = folder / f"{stem}.md", folder / f"{stem}.html"
    atomic_write_text(md_path, markdown if markdown.endswith("\n") else markdown + "\n")
    atomic_write_text(html_path, markdown_to_html(markdown, title))
    return md_path, html_path
