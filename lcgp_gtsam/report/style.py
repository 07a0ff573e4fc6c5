"""One style for every figure of the package: sizes, fonts, colours, units, legends.

Two styles exist. ``"screen"`` (the default) gives PNGs for the README and for looking at
results; ``"paper"`` gives what a paper prints: serif fonts at 8 pt, figures one column
(3.5 in) or, for figures of several panels, two columns (7.16 in) wide, written as vector
PDF. :func:`use_style` switches the style for the figures made inside it::

    from lcgp_gtsam.report import figures, style
    with style.use_style("paper"):
        figures.snapshots(scenario, trajectories, path="fig2.pdf")

Conventions every figure follows: axes in metres labelled ``"x (m)"`` (units in parentheses,
written the same way everywhere), one colour per robot (:func:`robot_colors`) named in a key,
anchors drawn as black squares, legends outside the data (:func:`legend_outside`), planners
that failed written as "failed" where their data would be (never a bar or a marker at an
invented value), error bars named with what they are and how many samples they rest on
(:func:`ci_label`).
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from lcgp_gtsam.errors import InputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.legend import Legend


@dataclass(frozen=True)
class Style:
    """Sizes and fonts of the figures.

    ``font_size``: the base size in points (legends and ticks are a step smaller);
    ``column_width`` / ``wide_width``: the width in inches of a one-panel / many-panel figure
    (None: each figure's own width); ``image_format``: the file type the commands write.
    """

    name: str
    font_size: float
    font_family: str
    dpi: float
    column_width: float | None
    wide_width: float | None
    image_format: str

    def size(self, width: float, height: float, *, wide: bool = False) -> tuple[float, float]:
        """A figure size for this style: ``(width, height)`` as drawn on screen, scaled to the
        column (or two-column) width of a paper, keeping its aspect ratio."""
        target = self.wide_width if wide else self.column_width
        if target is None:
            return (width, height)
        return (target, height * target / width)

    def rc(self) -> dict[Any, Any]:
        """The matplotlib settings of this style."""
        small = self.font_size - 1
        return {
            "font.size": self.font_size,
            "font.family": self.font_family,
            "axes.titlesize": self.font_size,
            "axes.labelsize": self.font_size,
            "xtick.labelsize": small,
            "ytick.labelsize": small,
            "legend.fontsize": small,
            "legend.title_fontsize": small,
            "figure.titlesize": self.font_size + 1,
            "mathtext.fontset": "dejavuserif" if self.font_family == "serif" else "dejavusans",
            "pdf.fonttype": 42,  # TrueType in the PDF: text stays text
            "svg.fonttype": "none",
        }


STYLES: dict[str, Style] = {
    "screen": Style("screen", 9.0, "sans-serif", 110.0, None, None, "png"),
    "paper": Style("paper", 8.0, "serif", 300.0, 3.5, 7.16, "pdf"),
}

#: The file types figures are written as (by their suffix).
FIGURE_FORMATS = ("png", "pdf", "svg")

_current: contextvars.ContextVar[Style] = contextvars.ContextVar(
    "figure_style", default=STYLES["screen"]
)


def get_style(name: str, field: str = "style") -> Style:
    """The style called ``name``; ``InputError`` naming ``field`` if there is none."""
    if name not in STYLES:
        raise InputError(field, f"unknown style {name!r} (choose from {', '.join(STYLES)})")
    return STYLES[name]


def current_style() -> Style:
    """The style figures are made in now (``"screen"`` outside :func:`use_style`)."""
    return _current.get()


@contextlib.contextmanager
def use_style(name: str | Style) -> Iterator[Style]:
    """Make the figures created inside the ``with`` block in style ``name``."""
    import matplotlib

    chosen = name if isinstance(name, Style) else get_style(name)
    token = _current.set(chosen)
    try:
        with matplotlib.rc_context(chosen.rc()):
            yield chosen
    finally:
        _current.reset(token)


def new_styled_figure(width: float, height: float, *, wide: bool = False) -> Figure:
    """A constrained-layout figure of (screen) size ``width`` x ``height`` in the current
    style."""
    from lcgp_gtsam.report.canvas import new_figure

    st = current_style()
    return new_figure(st.size(width, height, wide=wide), dpi=st.dpi, layout="constrained")


#: Animation frames in every style: inches and dots per inch (960 x 720 px, the map at least
#: 720 px high).
ANIMATION_SIZE = (9.6, 7.2)
ANIMATION_DPI = 100


def time_stamp(t: int, dt: float) -> str:
    """The time of timestep ``t`` for an animation's title: ``"t = 12 (6 s)"``."""
    return f"t = {t} ({t * dt:g} s)"


# -- colours and labels ----------------------------------------------------------------------

#: Anchors: black squares in every figure.
ANCHOR_COLOR = "black"
ANCHOR_MARKER = "s"
#: Colours of the robots that are not anchors, in robot order: tab10, then tab20's lighter
#: half, without the reds and greens that colour range edges by the LC (16 colours, then
#: repeated).
ROBOT_PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
    "#aec7e8",
    "#ffbb78",
    "#c5b0d5",
    "#c49c94",
    "#f7b6d2",
    "#c7c7c7",
    "#dbdb8d",
    "#9edae5",
)
#: Longest robot key drawn as a legend; larger teams are keyed by a note instead.
MAX_KEYED_ROBOTS = 24


def robot_colors(anchors: Iterable[bool]) -> list[str]:
    """One colour per robot: anchors black, the others from :data:`ROBOT_PALETTE` in order."""
    out: list[str] = []
    k = 0
    for anchor in anchors:
        if anchor:
            out.append(ANCHOR_COLOR)
        else:
            out.append(ROBOT_PALETTE[k % len(ROBOT_PALETTE)])
            k += 1
    return out


def robot_key(names: Sequence[str], anchors: Iterable[bool], colors: Sequence[str]) -> list[Any]:
    """Legend handles of a team: one entry per robot that is not an anchor, in its colour, and
    one black square naming the anchors (``"anchors a0, a1, a2"``; only their number when
    there are many). A team of more than :data:`MAX_KEYED_ROBOTS` robots gets one entry for
    the robots instead of one each."""
    from matplotlib.lines import Line2D

    flags = list(anchors)
    movers = [(n, c) for n, a, c in zip(names, flags, colors, strict=True) if not a]
    fixed = [n for n, a in zip(names, flags, strict=True) if a]
    if len(movers) > MAX_KEYED_ROBOTS:
        entries = [(f"{len(movers)} robots (one colour each)", ROBOT_PALETTE[0])]
    else:
        entries = movers
    handles: list[Any] = [
        Line2D([], [], ls="", marker="o", ms=5, color=color, label=name) for name, color in entries
    ]
    if fixed:
        shown = ", ".join(fixed)
        label = f"anchors {shown}" if len(fixed) <= 4 else f"{len(fixed)} anchors"
        if len(fixed) == 1:
            label = f"anchor {shown}"
        handles.append(
            Line2D([], [], ls="", marker=ANCHOR_MARKER, ms=5, color=ANCHOR_COLOR, label=label)
        )
    return handles


def ci_label(n: int | str | None, what: str = "mean") -> str:
    """The label of error bars: what they span and the sample size, e.g. ``"95% CI of the
    mean, N = 20 trials"`` (``n`` may be a range such as ``"4-20"``; None leaves N out)."""
    base = f"95% CI of the {what}"
    return base if n is None else f"{base}, N = {n} trials"


def metre_axes(ax: Axes, vertical: str = "y") -> None:
    """Label a map's axes in metres (``"x (m)"``, ``"y (m)"`` or ``"z (m)"``), equal aspect."""
    ax.set_xlabel("x (m)")
    ax.set_ylabel(f"{vertical} (m)")
    ax.set_aspect("equal")


def scale_bar(ax: Axes, span: float) -> None:
    """A scale bar in the lower right corner of a map: a round length near a fifth of
    ``span`` metres (the width of the map), labelled in metres (``gid="scale-bar"``)."""
    from matplotlib.lines import Line2D

    length = _round_length(span / 5.0)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    right = x1 - 0.04 * (x1 - x0)
    low = y0 + 0.05 * (y1 - y0)
    bar = Line2D([right - length, right], [low, low], color="black", lw=2.0, solid_capstyle="butt")
    bar.set_gid("scale-bar")
    ax.add_line(bar)
    ax.text(
        right - length / 2,
        low + 0.015 * (y1 - y0),
        f"{length:g} m",
        ha="center",
        va="bottom",
        fontsize="small",
        gid="scale-bar-label",
    )


def _round_length(target: float) -> float:
    """The largest of 1, 2, 5 times a power of ten that is at most ``target`` (> 0)."""
    import math

    if not target > 0:
        return 1.0
    power = 10.0 ** math.floor(math.log10(target))
    for step in (5.0, 2.0, 1.0):
        if step * power <= target:
            return step * power
    return power


def legend_outside(
    owner: Axes | Figure,
    handles: Sequence[Any],
    *,
    where: str = "right",
    ncol: int = 1,
    title: str | None = None,
) -> Legend:
    """A legend outside the data: right of the axes (``where="right"``) or below the
    figure's panels (``"below"``, for a figure whose ``owner`` is the figure)."""
    from matplotlib.figure import Figure

    if where == "below":
        if not isinstance(owner, Figure):
            raise InputError("where", "a legend below the panels belongs to the figure")
        return owner.legend(
            handles=list(handles),
            loc="outside lower center",
            ncol=max(1, ncol),
            frameon=False,
            title=title,
        )
    if isinstance(owner, Figure):
        return owner.legend(
            handles=list(handles), loc="outside right upper", frameon=False, title=title
        )
    return owner.legend(
        handles=list(handles),
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        frameon=False,
        ncol=max(1, ncol),
        title=title,
    )
