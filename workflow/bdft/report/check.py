"""What a reader of the page can check without a browser (standard library only): the rows of
every table shown inline (outside a collapsed ``<details>``), numbers printed with too many
decimals, references to the project's tracker, and links or images that leave the report
directory. ``bdft bundle`` refuses a report that is not self-contained
(:func:`outside_links`); the tests assert the rest on the tiny workflow's page."""

from __future__ import annotations

import os
import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

#: The most rows a table shown inline may have; a longer one is collapsed (``<details>``) or
#: left to its TSV file.
MAX_INLINE_ROWS = 30
#: A number printed with this many decimals or more is not rounded to its precision.
MAX_DECIMALS = 7
#: References to the project's tracker, which mean nothing to a reader of the report.
TRACKER = re.compile(r"\b(?:issue|pull request|PR)\s*#?\d+|(?<![\w&])#\d+\b", re.IGNORECASE)
LONG_DECIMAL = re.compile(rf"\d\.\d{{{MAX_DECIMALS},}}")
#: The one wording of a value the thesis does not give (bdft.report.format.NOT_STATED).
OTHER_WORDINGS = ("not stated as a number", "not stated in the thesis")


class _PageParser(HTMLParser):
    """Visible text, inline table rows and the local references of a page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.text: list[str] = []
        self.tables: list[int] = []  # rows of each table outside a <details>
        self.refs: list[str] = []  # href / src values that are not data: or anchors
        self._details = 0
        self._open: list[int | None] = []  # per open table: its row count (None: collapsed)
        self._skip = 0  # inside <style> / <script> / <title>

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "details":
            self._details += 1
        elif tag == "table":
            self._open.append(None if self._details else 0)
        elif tag == "tr" and self._open and self._open[-1] is not None:
            self._open[-1] += 1
        elif tag in ("style", "script", "title"):
            self._skip += 1
        for key in ("href", "src"):
            v = a.get(key)
            if v and not v.startswith(("data:", "#", "mailto:")):
                self.refs.append(v)

    def handle_endtag(self, tag):
        if tag == "details":
            self._details = max(0, self._details - 1)
        elif tag == "table" and self._open:
            rows = self._open.pop()
            if rows is not None:
                self.tables.append(max(0, rows - 1))  # the header row
        elif tag in ("style", "script", "title"):
            self._skip = max(0, self._skip - 1)

    def handle_data(self, data):
        if not self._skip:
            self.text.append(data)


def parse_page(html: str) -> _PageParser:
    parser = _PageParser()
    parser.feed(html)
    parser.close()
    return parser


def visible_text(html: str) -> str:
    """The page's text (what a reader sees when every ``<details>`` is open)."""
    return " ".join(" ".join(parse_page(html).text).split())


def page_findings(html: str) -> dict[str, list]:
    """What makes a page hard to read: ``long_tables`` (row counts above
    :data:`MAX_INLINE_ROWS` of tables not collapsed), ``long_decimals`` (numbers printed with
    :data:`MAX_DECIMALS` or more decimals), ``tracker`` (references to the project's tracker),
    ``wordings`` (other wordings of a value the thesis does not give)."""
    page = parse_page(html)
    text = " ".join(" ".join(page.text).split())
    return {
        "long_tables": [n for n in page.tables if n > MAX_INLINE_ROWS],
        "long_decimals": sorted(set(LONG_DECIMAL.findall(text))),
        "tracker": sorted(set(m.group(0) for m in TRACKER.finditer(text))),
        "wordings": [w for w in OTHER_WORDINGS if w in text]
        + (["thesis not in the thesis"] if ">thesis not in the thesis<" in html else []),
    }


def max_inline_rows(html: str) -> int:
    """The rows of the longest table shown inline (0 without tables)."""
    return max(parse_page(html).tables, default=0)


def outside_links(page: str | os.PathLike, root: str | os.PathLike | None = None) -> list[str]:
    """The links and images of the HTML file ``page`` that point outside ``root`` (default:
    the page's directory) or to a file that is not there: what breaks when the directory is
    copied alone. Absolute URLs (http://...) count as outside."""
    page = Path(page)
    root = Path(root or page.parent).resolve()
    out = []
    for ref in parse_page(page.read_text(encoding="utf-8")).refs:
        url = urlparse(ref)
        if url.scheme or url.netloc:
            out.append(ref)
            continue
        target = (page.parent / unquote(url.path)).resolve()
        if not target.is_relative_to(root) or not target.exists():
            out.append(ref)
    return sorted(set(out))
