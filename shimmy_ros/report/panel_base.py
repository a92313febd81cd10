"""Report panel interface: the :class:`Panel` base class and the drawing helpers all panels share.

A panel is a small object with a ``name``, a ``file_name``, :meth:`Panel.skip_reason` (None when the
run has the data it needs; :meth:`Panel.wanted` is its boolean form) and :meth:`Panel.draw`, which
returns a :class:`matplotlib.figure.Figure` (a new one, or the figure/subfigure it is given, so
panels can also be composed onto one page). :meth:`Panel.render` returns the figure and the numbers
the panel computed for the summary (empty for most). Figures are built without pyplot (no global
state); saving them to PNG uses the Agg renderer. No equations here: the panels are in
:mod:`shimmy_ros.report.panels` and :mod:`shimmy_ros.report.stability_chart`.
"""

from __future__ import annotations

from typing import Any, ClassVar

from matplotlib.figure import Figure, SubFigure

from shimmy_ros.report.run_data import RunData

__all__ = ["Panel", "figure_or_new", "mark_kicks"]


def figure_or_new(figure: Figure | SubFigure | None, size: tuple[float, float]) -> Figure | SubFigure:
    """Return ``figure``, or a new constrained-layout Figure of ``size`` [in] if it is None."""
    return Figure(figsize=size, layout="constrained") if figure is None else figure


class Panel:
    """Base class of report panels; subclasses set ``name``/``file_name``/``title`` and draw."""

    name: ClassVar[str] = ""
    file_name: ClassVar[str] = ""
    title: ClassVar[str] = ""

    def skip_reason(self, run: RunData) -> str | None:
        """Return why this panel cannot be drawn for ``run`` (None if it can)."""
        return None

    def wanted(self, run: RunData) -> bool:
        """Return True if ``run`` has the data this panel needs."""
        return self.skip_reason(run) is None

    def draw(self, run: RunData, figure: Figure | SubFigure | None = None) -> Figure | SubFigure:
        """Draw the panel into ``figure`` (a new Figure if None) and return it."""
        raise NotImplementedError

    def render(self, run: RunData) -> tuple[Figure | SubFigure, dict[str, Any]]:
        """Return the drawn figure and the numbers computed on the way (for the summary)."""
        return self.draw(run), {}

    def __repr__(self) -> str:
        """Return the class and panel name."""
        return f"{type(self).__name__}({self.name!r})"


def mark_kicks(run: RunData, axes, label_axis=None) -> None:
    """Mark the run's yaw-rate kicks on ``axes`` (dashed lines), with their size [rad/s] on ``label_axis``."""
    if run.kicks is None:
        return
    for i, (t, kick) in enumerate(zip(run.kicks.t_s, run.kicks.value, strict=True)):
        for ax in axes:
            ax.axvline(
                t, color="tab:purple", lw=0.8, ls="--", label="kick" if (i == 0 and ax is axes[0]) else None
            )
        if label_axis is not None:
            label_axis.annotate(
                f"{kick:+g} rad/s",
                (t, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -2),
                textcoords="offset points",
                va="top",
                fontsize=7,
                color="tab:purple",
            )
