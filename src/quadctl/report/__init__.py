"""One self-contained, interactive HTML report per study (``quadctl report OUT_DIR``, ``--report``).

The report is built from a study's output folder, whatever command wrote it
(``quadctl paper``, ``sweep``, ``tune``, ``margins``; ``track``, ``attitude`` or
``analyze`` with ``--out``), and written into it as ``report.html``: tables, and plotly
figures that zoom, pan and hide curves, with plotly's JavaScript embedded, so
the file opens offline and fetches nothing. The figures are those of the
folder's figure files (:mod:`quadctl.figures`), drawn by plotly.

* :mod:`quadctl.report.folders`: which kind of folder it is, and reading it;
* :mod:`quadctl.report.html`: assembling the page, plotly.js made offline;
* :mod:`quadctl.report.pages`: the page of each kind, :func:`write_report`.

Needs the ``report`` extra (plotly, python-control): ``pip install 'quadctl[report]'``.
"""

from __future__ import annotations

from quadctl.extras import require

require("plotly", "the HTML report (quadctl report)")

from quadctl.report.pages import write_report  # noqa: E402  (after the check: the pages import plotly)

__all__ = ["write_report"]
