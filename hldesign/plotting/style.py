"""One figure style for the study, tune, linear, sweep and identification figures.

Every figure hldesign draws is built with matplotlib's object-oriented API
(:class:`matplotlib.figure.Figure` on an Agg canvas: the user's backend and pyplot state
are never touched) inside :func:`styled`, which fixes the fonts, line widths and grid of
this module's :data:`RC` for the duration of the drawing.  The conventions:

* **sizes**: full width :data:`WIDTH` [in], height per panel chosen by the figure;
  resolution :data:`DPI` [dots per inch] unless ``--dpi`` says otherwise;
* **fonts**: :data:`FONT` [pt] (base, title, legend, note);
* **one colour per magnet set** (:data:`MAGNET_COLOURS`: front blue / orange, rear green /
  red) with left solid and right dashed (:data:`MAGNET_LINESTYLES`), and a fixed colour
  per rig channel (:data:`CHANNEL_COLOURS`); other lines use :data:`CYCLE`;
* **limit lines** (clearance, capacity, a specified probability) in black, dashed, drawn
  with :func:`limit_line`, which tags them (``gid="limit"``) so tests and readers find
  them;
* **units in every label**: :func:`label` writes ``"quantity [unit]"`` (``[-]`` for a
  ratio); :func:`missing_units` lists the labels of a figure without one;
* legends outside the data (:func:`legend_outside`), logarithmic frequency axes with
  plain-number ticks (:func:`log_frequency_axis`), files in png, svg or pdf
  (:func:`save_figure`).
"""

from __future__ import annotations

import functools
import re
import textwrap
from pathlib import Path

__all__ = ["CHANNEL_COLOURS", "CYCLE", "DPI", "FONT", "FORMATS", "LIMIT", "MAGNET_COLOURS",
           "MAGNET_LINESTYLES", "MAGNET_SETS", "RC", "WIDTH", "channel_colour", "check_format",
           "label", "legend_outside", "limit_line", "limit_lines", "log_frequency_axis",
           "magnet_set", "magnet_style", "missing_units", "new_figure", "save_figure",
           "styled"]

#: Full figure width [in].
WIDTH = 10.0
#: Default raster resolution [dots per inch] (PNG).
DPI = 100
#: Font sizes [pt].
FONT = {"base": 9.0, "title": 10.0, "subtitle": 9.0, "legend": 7.0, "note": 7.0}
#: Output formats of every figure command (``--format``).
FORMATS = ("png", "svg", "pdf")

#: The four magnet sets of the capsule, in drawing order.
MAGNET_SETS = ("front_left", "front_right", "rear_left", "rear_right")
#: One colour per magnet set: front blue / orange, rear green / red.
MAGNET_COLOURS = {"front_left": "tab:blue", "front_right": "tab:orange",
                  "rear_left": "tab:green", "rear_right": "tab:red"}
#: Left solid, right dashed: coinciding left and right traces stay visible.
MAGNET_LINESTYLES = {"front_left": "-", "front_right": "--", "rear_left": "-",
                     "rear_right": "--"}
#: A fixed colour per rig channel (measured in grey, the model in the channel's colour).
CHANNEL_COLOURS = {"zb1": "tab:blue", "zb2": "tab:orange", "F1": "tab:green",
                   "F2": "tab:red", "ac": "tab:purple", "zg1": "tab:brown", "zg2": "tab:pink"}
#: Colours for lines that are neither a magnet set nor a rig channel.
CYCLE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
         "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: The style of a limit line (clearance, capacity, specified probability).
LIMIT = {"color": "k", "ls": (0, (6, 3)), "lw": 1.2}

#: matplotlib rcParams in force while a figure is drawn (:func:`styled`).
RC = {
    "font.size": FONT["base"],
    "axes.titlesize": FONT["title"],
    "axes.labelsize": FONT["base"],
    "xtick.labelsize": FONT["base"] - 1,
    "ytick.labelsize": FONT["base"] - 1,
    "legend.fontsize": FONT["legend"],
    "legend.frameon": False,
    "figure.titlesize": FONT["title"],
    "axes.grid": True,
    "axes.grid.which": "both",
    "grid.alpha": 0.3,
    "lines.linewidth": 1.0,
    "axes.prop_cycle": None,          # set in styled() (needs matplotlib's cycler)
    "svg.fonttype": "none",           # text stays text in SVG
    "pdf.fonttype": 42,               # TrueType in PDF (editable, embeddable)
    "savefig.dpi": DPI,
}


def _rc() -> dict:
    from cycler import cycler

    return {**RC, "axes.prop_cycle": cycler(color=list(CYCLE))}


def styled(func):
    """Decorator: draw the figure of ``func`` with this module's :data:`RC` in force.

    The rcParams are set only while ``func`` runs (``matplotlib.rc_context``): the
    user's own settings are restored afterwards.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(_rc()):
            return func(*args, **kwargs)

    return wrapper


def new_figure(height: float, nrows: int = 1, ncols: int = 1, *, width: float = WIDTH,
               sharex: bool = False, right: float | None = 0.78, layout: str | None = None,
               top_in: float = 0.5, bottom_in: float = 0.6):
    """A Figure on an Agg canvas and its axes, in this style.

    Parameters
    ----------
    height : float
        Figure height [in].
    nrows, ncols : int
        Panels.
    width : float
        Figure width [in] (default :data:`WIDTH`).
    sharex : bool
        Share the x axis between the panels.
    right : float or None
        Right edge of the panels as a fraction of the width (the rest holds the legends
        of :func:`legend_outside`); ``None`` with ``layout="constrained"``.
    layout : str, optional
        ``"constrained"`` for matplotlib's constrained layout instead of the fixed margins.
    top_in, bottom_in : float
        Fixed margins above and below the panels [in] (room for a title and the x label);
        kept in inches so that short and tall figures get the same room.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : numpy.ndarray of matplotlib.axes.Axes
        Shape ``(nrows, ncols)``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    if layout is None:
        fig.subplots_adjust(left=0.9 / width, right=right or 0.97, top=1 - top_in / height,
                            bottom=bottom_in / height, hspace=0.42, wspace=0.3)
    return fig, axes


def label(quantity: str, unit: str) -> str:
    """An axis label with its unit: ``label("gap excursion", "mm") == "gap excursion [mm]"``.

    ``unit`` ``""`` or ``"-"`` gives ``[-]`` (a ratio or a probability).
    """
    return f"{quantity} [{unit or '-'}]"


_UNIT = re.compile(r"\[[^\]]+\]")


def missing_units(fig) -> list[str]:
    """Axis labels of ``fig`` without a ``[unit]``, on the axes that draw data.

    A colour bar or an axis labelled as an index (``"span index"``) counts as labelled;
    an empty x label on a panel that shares its x axis with a labelled one is fine.

    Returns
    -------
    list of str
        ``"<axes title>: x|y label '<text>'"`` per offending label (empty when every
        label carries a unit).
    """
    out = []
    drawn = [ax for ax in fig.axes if ax.get_visible() and (ax.lines or ax.collections
                                                             or ax.patches)]
    xlabelled = any(ax.get_xlabel() for ax in drawn)
    for ax in drawn:
        for which, text in (("y", ax.get_ylabel()), ("x", ax.get_xlabel())):
            if not text and which == "x" and xlabelled:
                continue
            if not (_UNIT.search(text) or text.endswith("index")):
                out.append(f"{ax.get_title() or '(untitled)'}: {which} label {text!r}")
    return out


def magnet_set(channel: str) -> str | None:
    """The magnet set a channel name refers to (``"gap_vertical_front_left"`` ->
    ``"front_left"``), or ``None``."""
    for s in MAGNET_SETS:
        if channel.endswith(s) or f"_{s}_" in channel:
            return s
    return None


def magnet_style(channel: str, index: int = 0) -> dict:
    """``color`` and ``ls`` of a channel: its magnet set's, else the ``index``-th of
    :data:`CYCLE` (solid)."""
    s = magnet_set(channel)
    if s is not None:
        return {"color": MAGNET_COLOURS[s], "ls": MAGNET_LINESTYLES[s]}
    return {"color": CYCLE[index % len(CYCLE)], "ls": "-"}


def channel_colour(channel: str, index: int = 0) -> str:
    """The colour of a rig channel (:data:`CHANNEL_COLOURS`) or a magnet set, else the
    ``index``-th of :data:`CYCLE`."""
    if channel in CHANNEL_COLOURS:
        return CHANNEL_COLOURS[channel]
    return magnet_style(channel, index)["color"]


def limit_line(ax, value: float, text: str | None = None, *, axis: str = "y", **style):
    """Draw a limit (a clearance, a capacity, a specified probability) as a tagged line.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    value : float
        Where, in the axis' data unit.
    text : str, optional
        Legend entry (with its unit, e.g. ``"clearance 2 mm"``).
    axis : {"y", "x"}
        ``"y"``: a horizontal line at ``y = value``; ``"x"``: a vertical one.
    **style
        Overrides of :data:`LIMIT` (e.g. ``color``).

    Returns
    -------
    matplotlib.lines.Line2D
        The line, with ``gid == "limit"``.
    """
    kw = {**LIMIT, **style}
    line = (ax.axhline if axis == "y" else ax.axvline)(value, label=text, **kw)
    line.set_gid("limit")
    return line


def limit_lines(ax) -> list:
    """The limit lines drawn on ``ax`` by :func:`limit_line`."""
    return [ln for ln in ax.lines if ln.get_gid() == "limit"]


def legend_outside(ax, width: int = 34, **kw) -> None:
    """The legend outside the axes, on the right, long entries wrapped to ``width``
    characters; nothing when the axes have no labelled artist."""
    handles, labels = ax.get_legend_handles_labels()
    labels = ["\n".join(textwrap.wrap(t, width)) or t for t in labels]
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0, **kw)


def log_frequency_axis(ax, fmin: float, fmax: float, axis: str = "x") -> None:
    """A logarithmic frequency axis from ``fmin`` to ``fmax`` [Hz] with plain-number
    ticks (1, 2, 5, 10, 20, ...): a 5.92 Hz line reads as 5.92 Hz, not as 10^0.77."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    a = ax.xaxis if axis == "x" else ax.yaxis
    (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
    (ax.set_xlim if axis == "x" else ax.set_ylim)(fmin, fmax)
    ticks = [m * 10.0**e for e in range(-3, 5) for m in (1, 2, 5)
             if fmin <= m * 10.0**e <= fmax]
    a.set_major_locator(FixedLocator(ticks))
    a.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    a.set_minor_formatter(NullFormatter())


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else a :class:`~hldesign.errors.ParameterError`
    naming it."""
    from hldesign.errors import ParameterError

    if fmt not in FORMATS:
        raise ParameterError(f"figure format {fmt!r}: use one of {', '.join(FORMATS)}")
    return fmt


def save_figure(fig, path, dpi: float | None = None) -> Path:
    """Write ``fig`` to ``path`` in the format of its suffix (png, svg, pdf); return the path.

    Written atomically (:func:`hldesign.atomic.save_figure_atomic`) and reproducibly (no
    software / creator stamp in the file).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Target; its suffix chooses the format.
    dpi : float, optional
        Raster resolution [dots per inch] (PNG; default :data:`DPI`).

    Returns
    -------
    pathlib.Path
    """
    from hldesign.atomic import save_figure_atomic

    path = Path(path)
    fmt = check_format(path.suffix.lstrip(".").lower())
    kwargs = {"pil_kwargs": {"compress_level": 2}} if fmt == "png" else {}
    metadata = {"Software": None} if fmt == "png" else {"Creator": None} if fmt == "svg" \
        else {"Creator": None, "Producer": None}
    save_figure_atomic(fig, path, dpi=dpi or DPI, metadata=metadata, **kwargs)
    return path
