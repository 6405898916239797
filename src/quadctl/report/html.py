"""Assembling a report: one self-contained HTML page, plotly's JavaScript inside, nothing fetched.

A :class:`Page` is a title and a list of :class:`Section`; a section holds
blocks, each an HTML fragment (:func:`table`, :func:`paragraph`, ...) or a
figure with a key (:class:`Plot`, a :class:`quadctl.figures.Figure` drawn by plotly). :func:`render` writes the page:
a table of contents, the sections, every figure's data as JSON, and
plotly.js once, from the installed plotly package.

**Offline.** The page loads nothing: no script, style, font or image comes
from outside the file. plotly.js's own source names addresses: the XML
namespace names of SVG, which the browser's DOM needs as strings and never
fetches; the map-tile, font and CDN addresses of trace types a report does
not draw (maps, geography); links in messages and licence comments.
:func:`offline_plotlyjs` rewrites them so the file holds no address a
browser could follow: in the namespace names the colon is escaped as
``\\u003a`` inside the JavaScript string (the same string at run time), in
every other address the scheme becomes ``offline-disabled:``, so that even a
map trace added by hand could fetch nothing.

Each plot is a ``<div class="plot" data-plot="KEY">``, drawn when it comes
within 600 px of the window (a page of twenty plots opens at once; all are
drawn before printing); once drawn, the div gets ``data-rendered="1"``
(``data-error`` with the message if drawing failed), which the browser tests
wait for.
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime

import plotly.graph_objects as go
from plotly.io import to_json
from plotly.offline import get_plotlyjs

from quadctl import __version__
from quadctl.figures import Figure
from quadctl.figures.render_plotly import to_plotly

#: Where the XML namespace names of SVG and XHTML live; kept, with the colon escaped.
_NAMESPACE_HOST = "www.w3.org/"
_URL = re.compile(r"https?://")
#: Height (px) of a plot whose figure does not set one (plotly's default).
_DEFAULT_HEIGHT = 450
#: plotly's configuration of every plot: no logo link, no cloud button, PNG export at twice the resolution.
PLOT_CONFIG = {
    "displaylogo": False,
    "responsive": True,
    "showLink": False,
    "showSendToCloud": False,
    "modeBarButtonsToRemove": ["sendDataToCloud"],
    "toImageButtonOptions": {"format": "png", "scale": 2},
}

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0; color: #222; }
header { background: #26415c; color: white; padding: 16px 28px; }
header h1 { margin: 0 0 4px 0; font-size: 1.5em; }
header p { margin: 0; opacity: 0.85; font-size: 0.9em; }
nav { padding: 8px 28px; background: #eef2f6; font-size: 0.9em; position: sticky; top: 0; z-index: 10; }
nav a { margin-right: 16px; color: #26415c; text-decoration: none; }
main { padding: 0 28px 40px 28px; max-width: 1400px; }
section { margin-top: 28px; }
h2 { border-bottom: 2px solid #26415c; padding-bottom: 4px; }
h3 { margin-top: 22px; }
table { border-collapse: collapse; margin: 10px 0; font-size: 0.88em; }
th, td { border: 1px solid #ccd; padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #eef2f6; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.failed td { background: #fdeaea; }
.note { color: #555; font-size: 0.9em; max-width: 1100px; }
.plot { width: 100%; }
pre { background: #f6f6f6; padding: 10px; overflow-x: auto; font-size: 0.82em; }
details { margin: 8px 0; }
"""

_RENDER = """
function draw(div) {
  if (div.dataset.state) { return; }
  div.dataset.state = "drawing";
  var fig = JSON.parse(document.getElementById(div.id + "-data").textContent);
  Plotly.newPlot(div, fig.data, fig.layout, CONFIG).then(function () {
    div.setAttribute("data-rendered", "1");
  }).catch(function (err) {
    div.setAttribute("data-error", String(err));
    console.error("plot " + div.dataset.plot + ": " + err);
  });
}
var plots = document.querySelectorAll("div.plot");
var near = new IntersectionObserver(function (entries) {
  entries.forEach(function (e) { if (e.isIntersecting) { near.unobserve(e.target); draw(e.target); } });
}, {rootMargin: "600px"});
plots.forEach(function (div) { near.observe(div); });
window.addEventListener("beforeprint", function () { plots.forEach(draw); });
"""


@dataclass(frozen=True)
class Plot:
    """A figure on the page, drawn by plotly (:mod:`quadctl.figures.render_plotly`); ``key`` names it
    (``data-plot``), unique on the page."""

    key: str
    figure: Figure


@dataclass
class Section:
    """A titled part of the page; ``anchor`` is its id for the table of contents."""

    title: str
    anchor: str
    blocks: list[str | Plot] = field(default_factory=list)


@dataclass
class Page:
    """A whole report: title, one line under it, and the sections."""

    title: str
    subtitle: str
    sections: list[Section]


def escape(text: object) -> str:
    """Text made safe for HTML."""
    return html.escape(str(text), quote=True)


def paragraph(text: str, note: bool = False) -> str:
    """A paragraph of plain text (escaped); ``note`` sets it in the smaller grey of remarks."""
    cls = ' class="note"' if note else ""
    return f"<p{cls}>{escape(text)}</p>"


def heading(text: str) -> str:
    """A sub-heading within a section."""
    return f"<h3>{escape(text)}</h3>"


def preformatted(text: str, summary: str | None = None) -> str:
    """Preformatted text; with ``summary``, folded under it."""
    block = f"<pre>{escape(text)}</pre>"
    return f"<details><summary>{escape(summary)}</summary>{block}</details>" if summary else block


def _numeric(value: object) -> bool:
    """Whether a cell holds a number (or the "-" of a missing one), set right-aligned."""
    text = str(value).split(" ")[0]
    try:
        float(text)
    except ValueError:
        return text == "-"
    return True


def table(
    header: Sequence[str], rows: Sequence[Sequence[object]], failed: Sequence[bool] | None = None
) -> str:
    """An HTML table: numbers right-aligned, text left-aligned; rows marked ``failed`` shaded."""

    def cell(value: object) -> str:
        return f'<td class="{"num" if _numeric(value) else "text"}">{escape(value)}</td>'

    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = []
    for k, row in enumerate(rows):
        cls = ' class="failed"' if failed is not None and failed[k] else ""
        body.append(f"<tr{cls}>" + "".join(cell(v) for v in row) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def offline_plotlyjs() -> str:
    """plotly.js from the installed plotly package, with no followable address left (module docstring)."""

    def rewrite(match: re.Match[str]) -> str:
        scheme = match.group(0)[:-3]
        after = match.string[match.end() : match.end() + len(_NAMESPACE_HOST)]
        return f"{scheme}\\u003a//" if after == _NAMESPACE_HOST else "offline-disabled://"

    return _URL.sub(rewrite, get_plotlyjs())


def _script_json(fig: go.Figure) -> str:
    """The figure as JSON that cannot close the script element it sits in."""
    return to_json(fig, validate=False, remove_uids=True).replace("</", "<\\/")


def render(page: Page) -> str:
    """The page as one self-contained HTML document."""
    toc = "".join(f'<a href="#{escape(s.anchor)}">{escape(s.title)}</a>' for s in page.sections)
    parts, data = [], []
    n = 0
    keys: set[str] = set()
    for section in page.sections:
        parts.append(f'<section id="{escape(section.anchor)}"><h2>{escape(section.title)}</h2>')
        for block in section.blocks:
            if isinstance(block, Plot):
                if block.key in keys:
                    raise ValueError(f"plot key {block.key!r} twice on the page")
                keys.add(block.key)
                n += 1
                drawn = to_plotly(block.figure)
                height = drawn.layout.height or _DEFAULT_HEIGHT
                parts.append(
                    f'<div class="plot" id="plot-{n}" data-plot="{escape(block.key)}" '
                    f'style="height: {height}px"></div>'
                )
                data.append(
                    f'<script type="application/json" id="plot-{n}-data">{_script_json(drawn)}</script>'
                )
            else:
                parts.append(block)
        parts.append("</section>")
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    about = f"{escape(page.subtitle)} &middot; quadctl {escape(__version__)} &middot; written {stamp}"
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{escape(page.title)}</title>",
            f"<style>{_STYLE}</style>",
            f"<script>{offline_plotlyjs()}</script>",
            "</head><body>",
            f"<header><h1>{escape(page.title)}</h1><p>{about}</p></header>",
            f"<nav>{toc}</nav>",
            "<main>",
            *parts,
            "</main>",
            *data,
            f"<script>var CONFIG = {json.dumps(PLOT_CONFIG)};{_RENDER}</script>",
            "</body></html>",
        ]
    )


__all__ = [
    "PLOT_CONFIG",
    "Page",
    "Plot",
    "Section",
    "escape",
    "heading",
    "offline_plotlyjs",
    "paragraph",
    "preformatted",
    "render",
    "table",
]
