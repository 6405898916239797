"""Every figure of quadctl, built once as data and drawn by two thin back ends.

* :mod:`quadctl.figures.spec`: a figure as data (:class:`Figure`, :class:`Panel`, :class:`Trace`,
  :class:`Axis`, :class:`Level`, :class:`View`, :class:`Style`);
* the builders, by subject: :mod:`~quadctl.figures.flights` (the attitude study's and a
  closed-loop flight's figures, Figures 4-16), :mod:`~quadctl.figures.analysis` (Bode plots and
  poles of the linear analysis, and the files of ``quadctl analyze --out``),
  :mod:`~quadctl.figures.campaigns` (a sweep's failures and distributions),
  :mod:`~quadctl.figures.tuning` (the fronts of a tuning);
* the back ends: :mod:`~quadctl.figures.render_matplotlib` (the PNG, SVG and PDF files:
  ``to_matplotlib``, ``save``) and :mod:`~quadctl.figures.render_plotly` (the report's
  interactive plots, ``to_plotly``; needs the ``report`` extra).

A figure's content (which curves, which bounds, which labels and titles) is decided by its
builder alone; a back end only knows how to draw each kind of trace. A new figure is one builder
returning a :class:`Figure`. Importing this package or a builder imports neither plotting library.
"""

from __future__ import annotations

from quadctl.figures.spec import WHOLE_RUN, Axis, Figure, Level, Panel, Style, Trace, View

__all__ = ["WHOLE_RUN", "Axis", "Figure", "Level", "Panel", "Style", "Trace", "View"]
