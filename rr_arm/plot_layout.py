"""How rr_arm's figures look and are laid out: one style, and legends and labels that cover nothing.

PLOT_STYLE (grid, font sizes, colours) is set once for every figure; each
plot function of rr_arm.plotting and rr_arm.study_plots draws under it (``styled``) and puts its
legends where they cover no data (``place_legend``: the first free spot
inside the axes, or beside them; ``legend_below``: under them) and its point
labels where they cover no other (rr_arm.point_labels); ``plain_log_ticks``
labels a log axis with plain numbers that do not overlap. ``TaskView`` is
how a task's coordinates are seen in a plane. matplotlib is imported inside
functions only, so simulating does not pay for it.
"""

import functools
import itertools

import numpy as np

from rr_arm.task import POSITION_AXES

# Colors shared across figures.
PATH_COLOR = "tab:green"
REFERENCE_COLOR = "tab:red"
X_COLOR, Y_COLOR, Z_COLOR = "tab:blue", "tab:orange", "tab:purple"
AXIS_COLORS = {"x": X_COLOR, "y": Y_COLOR, "z": Z_COLOR}

# The rcParams that every plot function draws under, set here once
# (python-control's _timeplot_defaults pattern); see styled.
PLOT_STYLE = {
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.fontsize": "small",
    "legend.framealpha": 0.9,
}

# Where a legend may go inside the axes, in order of preference.
LEGEND_LOCATIONS = (
    "upper right",
    "upper left",
    "lower left",
    "lower right",
    "upper center",
    "lower center",
    "center right",
    "center left",
)
CORNERS = ("upper right", "upper left", "lower left", "lower right")

# Clearances between a legend and the data (points): it keeps at least the
# first, takes the first preferred spot that keeps the second, and otherwise
# the spot that keeps the most.
CLEARANCES = (3.0, 6.0, 9.0, 12.0)


def styled(function):
    """Runs a plot function under ``matplotlib.rc_context(PLOT_STYLE)``."""

    @functools.wraps(function)
    def in_style(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(PLOT_STYLE):
            return function(*args, **kwargs)

    return in_style


def pyplot():
    import matplotlib.pyplot as plt

    return plt


def root_figure(ax):
    """The top-level Figure of ``ax`` (the figure itself, or a subfigure's parent)."""
    try:
        return ax.get_figure(root=True)
    except TypeError:  # matplotlib < 3.10 has no root=, and .figure is the root
        return ax.figure.figure


def new_axes(ax, figsize):
    """``ax``'s figure and ``ax``, or a new figure's axes when ``ax`` is None.

    Axes made by the caller, outside PLOT_STYLE, get its grid here.
    """
    if ax is None:
        fig, ax = pyplot().subplots(figsize=figsize, layout="constrained")
        return fig, ax
    import matplotlib

    if matplotlib.rcParams["axes.grid"]:
        ax.grid(True, alpha=matplotlib.rcParams["grid.alpha"])
    return ax.get_figure(), ax


def no_style(value):
    return value is None or str(value).lower() in ("", " ", "none")


class Obstacles:
    """What is drawn on an axes, in display coordinates, to keep a box off.

    Lines (their segments and markers, as thick as drawn), patches,
    collections, texts and anchored artists of ``ax``, except those in
    ``ignore``; and the polylines ``avoid`` (k×2 each, data coordinates),
    each widened by ``avoid_width`` (data units) on either side.
    """

    def __init__(self, ax, *, ignore=(), avoid=(), avoid_width=0.0):
        from matplotlib.path import Path

        self.ax = ax
        points_to_pixels = root_figure(ax).dpi / 72.0
        self._points_to_pixels = points_to_pixels
        self._paths, self._points, self._boxes = [], [], []
        skip = {id(artist) for artist in ignore}
        for line in ax.get_lines():
            if not line.get_visible() or id(line) in skip or not len(line.get_xydata()):
                continue
            path = line.get_transform().transform_path(line.get_path())
            if not no_style(line.get_linestyle()):
                self._paths.append((path, 0.5 * line.get_linewidth() * points_to_pixels, False))
            if not no_style(line.get_marker()):
                radius = 0.5 * line.get_markersize() + line.get_markeredgewidth()
                self._points.append((path.vertices, radius * points_to_pixels))
        for patch in ax.patches:
            if patch.get_visible() and id(patch) not in skip:
                path = patch.get_transform().transform_path(patch.get_path())
                width = 0.5 * (patch.get_linewidth() or 0.0) * points_to_pixels
                self._paths.append((path, width, bool(patch.get_fill())))
        for collection in ax.collections:
            if not collection.get_visible() or id(collection) in skip:
                continue
            offsets = np.asarray(collection.get_offsets())
            if len(offsets) and np.any(offsets):
                self._points.append((collection.get_offset_transform().transform(offsets), 5.0))
            else:
                for path in collection.get_paths():
                    self._paths.append((collection.get_transform().transform_path(path), 1.0, True))
        for text in ax.texts:
            if text.get_visible() and id(text) not in skip and text.get_text():
                self._boxes.append(text.get_window_extent())
                arrow = getattr(text, "arrow_patch", None)
                if arrow is not None:
                    self._boxes.append(arrow.get_window_extent())
        for artist in ax.artists:
            if artist.get_visible() and id(artist) not in skip:
                self._boxes.append(artist.get_window_extent())
        if len(avoid):
            origin = ax.transData.transform([0.0, 0.0])
            widths = ax.transData.transform([avoid_width, avoid_width]) - origin
            width = float(np.abs(widths).max())
            for polyline in avoid:
                polyline = np.atleast_2d(polyline)
                path = Path(ax.transData.transform(polyline))
                if len(polyline) > 1:
                    self._paths.append((path, width, False))
                self._points.append((path.vertices, width))

    def hits(self, bbox, clearance=CLEARANCES[0]):
        """How many of the obstacles come within ``clearance`` (points) of ``bbox`` (display)."""
        box = bbox.padded(clearance * self._points_to_pixels)
        count = 0
        for path, width, filled in self._paths:
            count += bool(path.intersects_bbox(box.padded(width), filled=filled))
        for points, radius in self._points:
            near = box.padded(radius)
            count += int(
                np.count_nonzero(
                    (points[:, 0] >= near.x0)
                    & (points[:, 0] <= near.x1)
                    & (points[:, 1] >= near.y0)
                    & (points[:, 1] <= near.y1)
                )
            )
        count += sum(bool(other.overlaps(box)) for other in self._boxes)
        return count

    def free(self, bbox, clearance=CLEARANCES[0]):
        """Whether ``bbox`` (display) lies inside the axes, ``clearance`` (points) from all."""
        inside = self.ax.bbox.padded(-1.0)
        return (
            bbox.x0 >= inside.x0
            and bbox.x1 <= inside.x1
            and bbox.y0 >= inside.y0
            and bbox.y1 <= inside.y1
            and not self.hits(bbox, clearance)
        )

    def room(self, bbox):
        """How many of CLEARANCES ``bbox`` (display) keeps from everything (0: not free)."""
        return sum(1 for _ in itertools.takewhile(lambda c: self.free(bbox, c), CLEARANCES))


def place_legend(
    ax,
    *,
    locations=LEGEND_LOCATIONS,
    ncols=(1,),
    ignore=(),
    avoid=(),
    avoid_width=0.0,
    grow=False,
    **kwargs,
):
    """Puts ``ax``'s legend on a spot inside the axes that covers no data.

    Tries each of ``ncols`` (column counts) at each of ``locations`` and
    takes the first clear of the data by CLEARANCES[1], or else the one
    clearest of it; where none is free, the legend goes beside the axes,
    to the right.

    Args:
        ignore, avoid, avoid_width: as Obstacles takes them.
        grow: widen the figure by the legend's width when it goes beside
            the axes (for a figure made for this axes alone).
        kwargs: passed to ``ax.legend`` (e.g. ``handles=``).

    Returns:
        The Legend.
    """
    root = root_figure(ax)
    root.draw_without_rendering()  # lays the axes out where they will be drawn
    obstacles = Obstacles(ax, ignore=ignore, avoid=avoid, avoid_width=avoid_width)
    best = (0, None)
    for ncol in ncols:
        for loc in locations:
            room = obstacles.room(ax.legend(loc=loc, ncols=ncol, **kwargs).get_window_extent())
            if room > best[0]:
                best = (room, (loc, ncol))
            if room >= 2:
                break
        if best[0] >= 2:
            break
    if best[1] is not None:
        loc, ncol = best[1]
        return ax.legend(loc=loc, ncols=ncol, **kwargs)
    legend = ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), ncols=ncols[0], **kwargs)
    # An axes of fixed aspect, narrower than its place, keeps to the left of it,
    # so that the legend beside it stays inside the figure.
    ax.set_anchor("W")
    if grow:
        width, height = root.get_size_inches()
        root.set_size_inches(width + legend.get_window_extent().width / root.dpi, height)
        # The figure's content spans its width: trim what the aspect leaves over.
        for _ in range(3):
            root.draw_without_rendering()
            slack = (root.bbox.x1 - legend.get_window_extent().x1) / root.dpi - 0.1
            if abs(slack) < 0.05:
                break
            width, height = root.get_size_inches()
            root.set_size_inches(width - slack, height)
    return legend


def legend_below(ax, **kwargs):
    """Puts ``ax``'s legend under the axes, beneath its tick labels and x label: over nothing.

    For a figure whose data leaves no spot free inside the axes, and beside
    them a colour bar. The legend hangs a fixed distance (the height of the
    x axis's labels) below the axes, so a constrained layout that makes
    room for it keeps it clear of them.

    Args:
        kwargs: passed to ``ax.legend`` (e.g. ``ncols=``).

    Returns:
        The Legend.
    """
    from matplotlib.transforms import ScaledTranslation

    root = root_figure(ax)
    root.draw_without_rendering()
    labels = ax.bbox.y0 - ax.xaxis.get_tightbbox().y0  # pixels under the axes
    under = ax.transAxes + ScaledTranslation(0.0, -labels / root.dpi, root.dpi_scale_trans)
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=under, **kwargs)


def legend_is_clear(ax):
    """Whether ``ax``'s legend is beside the axes or covers no data inside them."""
    legend = ax.get_legend()
    box = legend.get_window_extent()
    if not ax.bbox.overlaps(box):
        return True
    return Obstacles(ax).free(box)


def place_legends(fig, requests, *, passes=3):
    """place_legend for several axes of one figure, until the layout settles.

    A legend that goes beside its axes moves the others; each pass places
    every legend again in the layout the previous pass left.

    Args:
        requests: (ax, place_legend keyword arguments) pairs.
    """
    for _ in range(passes):
        for ax, kwargs in requests:
            place_legend(ax, **kwargs)
        root_figure(fig.get_axes()[0]).draw_without_rendering()
        if all(legend_is_clear(ax) for ax, _ in requests):
            return


# The ticks between powers of ten that a log axis may label, densest first,
# by their leading digit: plain_log_ticks takes the first whose labels fit.
LOG_LABEL_DIGITS = ((2, 3, 4, 5, 6, 7, 8, 9), (2, 3, 5), (2, 5), (3,))


def plain_log_ticks(ax, *, gap=3.0):
    """Labels ``ax``'s log axes in plain numbers (0.5, 20, not 5×10⁻¹), none overlapping.

    Each power of ten in view is labelled, and of the ticks between them
    those of the first of LOG_LABEL_DIGITS whose labels, with the powers',
    keep ``gap`` points apart along the axis (where none does, the powers
    alone). Call it once the figure is laid out: it draws the figure to
    measure the labels.
    """
    from matplotlib.ticker import FuncFormatter

    root = root_figure(ax)
    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() != "log":
            continue
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        for digits in (*LOG_LABEL_DIGITS, ()):
            axis.set_minor_formatter(FuncFormatter(_digits_label(digits)))
            root.draw_without_rendering()
            if not _labels_overlap(axis, gap * root.dpi / 72.0):
                break


def _digits_label(digits):
    """A tick formatter: the plain number where its leading digit is one of ``digits``."""

    def label(value, _):
        leading = round(value / 10.0 ** np.floor(np.log10(value) + 1e-9))
        return f"{value:g}" if leading in digits else ""

    return label


def _labels_overlap(axis, gap):
    """Whether two of ``axis``'s drawn tick labels come within ``gap`` (pixels) along it."""
    along = 0 if axis.axis_name == "x" else 1
    # The axis keeps labels for ticks beyond its view too, where none is drawn.
    low, high = axis.axes.bbox.get_points()[:, along]
    spans = []
    for label in axis.get_ticklabels(which="both"):
        span = tuple(label.get_window_extent().get_points()[:, along])
        if label.get_visible() and label.get_text() and low <= sum(span) / 2 <= high:
            spans.append(span)
    spans.sort()
    return any(later[0] - earlier[1] < gap for earlier, later in itertools.pairwise(spans))


class TaskView:
    """How a figure looks at an arm: a plane of the world, or a view of a spatial task.

    For two task coordinates (e.g. x and y), or a ``plane`` named, the view
    is that plane, its first axis to the right; otherwise an orthographic
    projection seen from ``toward``, world z up where it can be (world y up
    in a view from above or below). ``TaskView.facing`` picks ``toward``
    from a run's motion.

    Args:
        task_coordinates: the arm's task coordinates, e.g. ("x", "y").
        plane: two world axes to look at, e.g. ("x", "z"), or None.
        toward: for a spatial task with no plane, the direction from the
            scene to the eye (world, any length); None: OBLIQUE, from the
            front right and above.
    """

    # The default camera of a spatial task: azimuth from +x and elevation (rad).
    AZIMUTH, ELEVATION = np.radians(-60.0), np.radians(22.0)
    OBLIQUE = np.array(
        [
            np.cos(ELEVATION) * np.cos(AZIMUTH),
            np.cos(ELEVATION) * np.sin(AZIMUTH),
            np.sin(ELEVATION),
        ]
    )
    # How near (rad) to the vertical a view counts as from above or below,
    # where world z, seen end on, is too short to be up; and how near to the
    # horizontal a view counts as from the side.
    NEAR = np.radians(10.0)

    def __init__(self, task_coordinates, *, plane=None, toward=None):
        # The positions of a pose task: what a figure of the arm shows.
        self.task_coordinates = tuple(a for a in task_coordinates if a in POSITION_AXES)
        self._rows = [POSITION_AXES.index(axis) for axis in self.task_coordinates]
        if plane is None and len(self._rows) == 2:
            plane = self.task_coordinates
        self.planar = plane is not None
        if self.planar:
            self.matrix = np.zeros((2, 3))
            for row, axis in enumerate(plane):
                self.matrix[row, POSITION_AXES.index(axis)] = 1.0
            self.labels = tuple(f"{axis} (m)" for axis in plane)
            return
        toward = self.OBLIQUE if toward is None else np.asarray(toward, dtype=float)
        toward = toward / np.linalg.norm(toward)
        up = np.eye(3)[2 if abs(toward[2]) < np.cos(self.NEAR) else 1]
        up = up - up.dot(toward) * toward
        up /= np.linalg.norm(up)
        self.matrix = np.vstack([np.cross(up, toward), up])
        self.labels = ("view (m); world x, y, z as the arrows show", "")

    @classmethod
    def facing(cls, task_coordinates, *, path, arm_points):
        """The view of a run that sees its path's extent and its arm's, or the task's plane.

        A spatial task is seen square to a plane that holds the path's
        principal direction (so that a straight path is drawn at its full
        length, however it lies) and, of the directions square to that, the
        one along which the path and the arm's joint points spread the most
        (each set weighed by its own covariance). The eye is above the
        plane, not under the floor, or, where the plane is all but vertical,
        on OBLIQUE's side of it. A path with no extent (a tool that only
        turns) is seen square to the plane that best fits the joint points.

        Args:
            task_coordinates: the arm's task coordinates.
            path: the path's signals (k×m, m; a pose's quaternion ignored).
            arm_points: the arm's joint points over the run (j×3, world, m).
        """
        view = cls(task_coordinates)
        if view.planar:
            return view
        path = view.positions(path)
        arm_points = np.atleast_2d(arm_points)
        path_spread = np.cov(path.T, bias=True)
        spread = path_spread + np.cov(arm_points.T, bias=True)
        extents, directions = np.linalg.eigh(path_spread)
        if extents[-1] > 1e-12:
            # The two directions square to the path's principal one.
            square = np.linalg.svd(directions[:, -1:].T)[2][1:].T
            _, within = np.linalg.eigh(square.T @ spread @ square)
            normal = square @ within[:, 0]
        else:
            normal = np.linalg.eigh(spread)[1][:, 0]
        side = np.eye(3)[2] if abs(normal[2]) > np.sin(cls.NEAR) else cls.OBLIQUE
        toward = normal if normal.dot(side) >= 0 else -normal
        return cls(task_coordinates, toward=toward)

    @property
    def T_VW(self):
        """The 3×4 projection for Drake's PlanarSceneGraphVisualizer."""
        return np.vstack([np.hstack([self.matrix, np.zeros((2, 1))]), [0.0, 0.0, 0.0, 1.0]])

    def world(self, points):
        """World points (k×3, m) in the view (k×2)."""
        return np.atleast_2d(points) @ self.matrix.T

    def positions(self, points):
        """Signals' positions (k×m, m; a pose's quaternion ignored) as world points (k×3).

        Untracked coordinates are at 0.
        """
        points = np.atleast_2d(points)[:, : len(self._rows)]
        world = np.zeros((len(points), 3))
        world[:, self._rows] = points
        return world

    def task(self, points):
        """Signals' positions (k×m, m; a pose's quaternion ignored) in the view (k×2)."""
        return self.world(self.positions(points))

    def draw_axes(self, ax, *, length=22.0, ignore=(), avoid=(), avoid_width=0.0):
        """Draws the world's x, y and z directions in a free corner (spatial views only).

        The arrows go in the corner of the axes with the most room to the
        data (as Obstacles finds it from ``ignore``, ``avoid`` and
        ``avoid_width``), or, where none is free, the least covered one.

        Args:
            length: a unit vector's length in the view (points).

        Returns:
            The AnchoredOffsetbox holding the arrows, or None for a planar view.
        """
        if self.planar:
            return None
        from matplotlib.offsetbox import AnchoredOffsetbox, DrawingArea
        from matplotlib.patches import FancyArrowPatch
        from matplotlib.text import Text

        tips = self.matrix.T * length  # one row per world axis, in points
        norms = np.maximum(np.linalg.norm(tips, axis=1, keepdims=True), 1e-9)
        labels = tips + 7.0 * tips / norms
        low = np.minimum(labels.min(axis=0), 0.0) - 5.0
        high = np.maximum(labels.max(axis=0), 0.0) + 5.0
        area = DrawingArea(*(high - low))
        for tip, label, axis in zip(tips - low, labels - low, POSITION_AXES, strict=True):
            area.add_artist(
                FancyArrowPatch(
                    -low, tip, arrowstyle="-|>", mutation_scale=7, color="0.35", lw=1, shrinkA=0
                )
            )
            area.add_artist(Text(*label, axis, color="0.25", ha="center", va="center"))
        root_figure(ax).draw_without_rendering()
        obstacles = Obstacles(ax, ignore=ignore, avoid=avoid, avoid_width=avoid_width)
        scores = []
        for loc in CORNERS:
            box = AnchoredOffsetbox(loc, child=area, pad=0.2, borderpad=0.4, frameon=False)
            ax.add_artist(box)
            extent = box.get_window_extent()
            scores.append((-obstacles.room(extent), obstacles.hits(extent), len(scores), loc))
            box.remove()
        loc = min(scores)[-1]
        box = AnchoredOffsetbox(loc, child=area, pad=0.2, borderpad=0.4, frameon=False)
        ax.add_artist(box)
        return box

    def limits(self, ax, points, margin=0.08):
        """Sets equal axis limits that hold every view point (k×2) with a margin."""
        low, high = points.min(axis=0), points.max(axis=0)
        half = 0.5 * (high - low).max() * (1.0 + 2 * margin) + 1e-3
        centre = 0.5 * (low + high)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
