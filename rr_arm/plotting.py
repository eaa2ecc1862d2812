"""Figures after the report: the arm's configurations, tracking, and model mismatch.

Each public plot function takes ``ax=`` or ``fig=`` and returns the figure;
none calls ``plt.show()``, so notebooks and the CLI share them. Each draws
under PLOT_STYLE and puts its legends where they cover no data: the first
free spot inside the axes, or beside them. matplotlib is imported here only,
so simulating does not pay for it.
"""

import functools
import itertools

import numpy as np

from rr_arm.task import TASK_AXES

# Colors shared across figures.
PATH_COLOR = "tab:green"
REFERENCE_COLOR = "tab:red"
X_COLOR, Y_COLOR, Z_COLOR = "tab:blue", "tab:orange", "tab:purple"
AXIS_COLORS = {"x": X_COLOR, "y": Y_COLOR, "z": Z_COLOR}

# The rcParams that every plot function draws under, set here once
# (python-control's _timeplot_defaults pattern); see _styled.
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


def _styled(function):
    """Runs a plot function under ``matplotlib.rc_context(PLOT_STYLE)``."""

    @functools.wraps(function)
    def styled(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(PLOT_STYLE):
            return function(*args, **kwargs)

    return styled


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _root_figure(ax):
    """The top-level Figure of ``ax`` (the figure itself, or a subfigure's parent)."""
    try:
        return ax.get_figure(root=True)
    except TypeError:  # matplotlib < 3.10 has no root=, and .figure is the root
        return ax.figure.figure


def _new_axes(ax, figsize):
    """``ax``'s figure and ``ax``, or a new figure's axes when ``ax`` is None.

    Axes made by the caller, outside PLOT_STYLE, get its grid here.
    """
    if ax is None:
        fig, ax = _pyplot().subplots(figsize=figsize, layout="constrained")
        return fig, ax
    import matplotlib

    if matplotlib.rcParams["axes.grid"]:
        ax.grid(True, alpha=matplotlib.rcParams["grid.alpha"])
    return ax.get_figure(), ax


def _no_style(value):
    return value is None or str(value).lower() in ("", " ", "none")


class _Obstacles:
    """What is drawn on an axes, in display coordinates, to keep a box off.

    Lines (their segments and markers, as thick as drawn), patches,
    collections, texts and anchored artists of ``ax``, except those in
    ``ignore``; and the polylines ``avoid`` (k×2 each, data coordinates),
    each widened by ``avoid_width`` (data units) on either side.
    """

    def __init__(self, ax, *, ignore=(), avoid=(), avoid_width=0.0):
        from matplotlib.path import Path

        self.ax = ax
        points_to_pixels = _root_figure(ax).dpi / 72.0
        self._points_to_pixels = points_to_pixels
        self._paths, self._points, self._boxes = [], [], []
        skip = {id(artist) for artist in ignore}
        for line in ax.get_lines():
            if not line.get_visible() or id(line) in skip or not len(line.get_xydata()):
                continue
            path = line.get_transform().transform_path(line.get_path())
            if not _no_style(line.get_linestyle()):
                self._paths.append((path, 0.5 * line.get_linewidth() * points_to_pixels, False))
            if not _no_style(line.get_marker()):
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
        ignore, avoid, avoid_width: as _Obstacles takes them.
        grow: widen the figure by the legend's width when it goes beside
            the axes (for a figure made for this axes alone).
        kwargs: passed to ``ax.legend`` (e.g. ``handles=``).

    Returns:
        The Legend.
    """
    root = _root_figure(ax)
    root.draw_without_rendering()  # lays the axes out where they will be drawn
    obstacles = _Obstacles(ax, ignore=ignore, avoid=avoid, avoid_width=avoid_width)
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


def _legend_is_clear(ax):
    """Whether ``ax``'s legend is beside the axes or covers no data inside them."""
    legend = ax.get_legend()
    box = legend.get_window_extent()
    if not ax.bbox.overlaps(box):
        return True
    return _Obstacles(ax).free(box)


def _place_legends(fig, requests, *, passes=3):
    """place_legend for several axes of one figure, until the layout settles.

    A legend that goes beside its axes moves the others; each pass places
    every legend again in the layout the previous pass left.

    Args:
        requests: (ax, place_legend keyword arguments) pairs.
    """
    for _ in range(passes):
        for ax, kwargs in requests:
            place_legend(ax, **kwargs)
        _root_figure(fig.get_axes()[0]).draw_without_rendering()
        if all(_legend_is_clear(ax) for ax, _ in requests):
            return


class TaskView:
    """How a figure looks at an arm: its task plane, or an oblique view of a spatial task.

    For two task coordinates (e.g. x and y) the view is that plane, the
    first coordinate to the right; for any other number, an oblique
    projection seen from the front right and above, z up.

    Args:
        task_coordinates: the arm's task coordinates, e.g. ("x", "y").
    """

    # The oblique view's camera: azimuth from +x and elevation (rad).
    AZIMUTH, ELEVATION = np.radians(-60.0), np.radians(22.0)

    def __init__(self, task_coordinates):
        self.task_coordinates = tuple(task_coordinates)
        self._rows = [TASK_AXES.index(axis) for axis in self.task_coordinates]
        self.planar = len(self._rows) == 2
        if self.planar:
            self.matrix = np.zeros((2, 3))
            self.matrix[0, self._rows[0]] = self.matrix[1, self._rows[1]] = 1.0
            self.labels = tuple(f"{axis} (m)" for axis in self.task_coordinates)
        else:
            az, el = self.AZIMUTH, self.ELEVATION
            right = np.array([-np.sin(az), np.cos(az), 0.0])
            toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            self.matrix = np.vstack([right, np.cross(toward, right)])
            self.labels = ("oblique view (m)", "")

    @property
    def T_VW(self):
        """The 3×4 projection for Drake's PlanarSceneGraphVisualizer."""
        return np.vstack([np.hstack([self.matrix, np.zeros((2, 1))]), [0.0, 0.0, 0.0, 1.0]])

    def world(self, points):
        """World points (k×3, m) in the view (k×2)."""
        return np.atleast_2d(points) @ self.matrix.T

    def task(self, points):
        """Task-coordinate points (k×m, m) in the view (k×2); untracked coordinates at 0."""
        points = np.atleast_2d(points)
        world = np.zeros((len(points), 3))
        world[:, self._rows] = points
        return self.world(world)

    def draw_axes(self, ax, *, length=22.0, ignore=(), avoid=(), avoid_width=0.0):
        """Draws the world's x, y and z directions in a free corner (oblique views only).

        The arrows go in the corner of the axes with the most room to the
        data (as _Obstacles finds it from ``ignore``, ``avoid`` and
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
        for tip, label, axis in zip(tips - low, labels - low, TASK_AXES, strict=True):
            area.add_artist(
                FancyArrowPatch(
                    -low, tip, arrowstyle="-|>", mutation_scale=7, color="0.35", lw=1, shrinkA=0
                )
            )
            area.add_artist(Text(*label, axis, color="0.25", ha="center", va="center"))
        _root_figure(ax).draw_without_rendering()
        obstacles = _Obstacles(ax, ignore=ignore, avoid=avoid, avoid_width=avoid_width)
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


def draw_workspace(ax, workspace):
    """Draws the constrained workspace's inner and outer circles on ``ax``."""
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    for radius, label in (
        (workspace.outer_radius, "workspace boundary r(δθ), r(π − δθ)"),
        (workspace.inner_radius, None),
    ):
        ax.plot(
            radius * np.cos(angles), radius * np.sin(angles), "--", color="0.6", lw=1, label=label
        )


def draw_arm(ax, kinematics, joint_positions, *, color, label, view=None):
    """Draws the arm's links from the plant's frame positions at ``joint_positions``."""
    view = view or TaskView(kinematics.task_coordinates)
    points = view.world(kinematics.link_points(joint_positions))
    ax.plot(points[:, 0], points[:, 1], "-", color=color, lw=4, solid_capstyle="round", label=label)
    ax.plot(points[:-1, 0], points[:-1, 1], "o", color="k", ms=5, zorder=3)
    ax.plot(points[-1, 0], points[-1, 1], "o", color=color, mec="k", ms=6, zorder=3)


@_styled
def plot_configurations(result, kinematics, *, workspace=None, waypoints=(), ax=None):
    """The report's Fig. 2: the arm at its initial, interim and final configurations.

    Args:
        result: a SimulationResult; its joint positions give the
            configurations at t = 0, mid-trajectory (half the path's
            duration) and the end.
        kinematics: the simulated arm's ArmKinematics, whose MultibodyPlant
            frames draw the links, in its task plane (or an oblique view of a
            spatial task).
        workspace: the shipped 2R's Workspace ring to draw, or None.
        waypoints: intermediate points to mark (m, task coordinates).
        ax: axes to draw on; a new figure when None (widened to hold the
            legend beside the axes when it fits nowhere inside).
    """
    grow = ax is None
    fig, ax = _new_axes(ax, (6.4, 6.0))
    view = TaskView(kinematics.task_coordinates)
    if workspace is not None:
        draw_workspace(ax, workspace)
    path, ee = view.task(result.path), view.task(result.ee_position)
    ax.plot(path[:, 0], path[:, 1], "-", color=PATH_COLOR, lw=2, label="Cartesian path")
    ax.plot(ee[:, 0], ee[:, 1], ":", color="k", lw=1, label="end effector")
    interim_time = result.path_duration / 2
    instants = [
        (0, "(a) initial, t = 0 s", "tab:blue"),
        (int(np.argmin(np.abs(result.time - interim_time))), "(b) interim", "tab:purple"),
        (len(result.time) - 1, "(c) final", "tab:red"),
    ]
    for index, label, color in instants:
        if index:
            label = f"{label}, t = {result.time[index]:.2g} s"
        draw_arm(ax, kinematics, result.joint_positions[index], color=color, label=label, view=view)
    ax.plot(*path[0], "s", color=PATH_COLOR, mec="k", ms=9, label="start x0", zorder=4)
    interim = instants[1][0]
    ax.plot(
        *path[interim],
        "o",
        color=PATH_COLOR,
        mec="k",
        ms=7,
        zorder=4,
        label=f"path point p(t) at t = {result.time[interim]:.2g} s",
    )
    ax.plot(
        *view.task(result.goal)[0], "*", color=PATH_COLOR, mec="k", ms=15, label="goal", zorder=4
    )
    if len(waypoints):
        marks = view.task(np.asarray(waypoints, dtype=float))
        ax.plot(marks[:, 0], marks[:, 1], "D", color=PATH_COLOR, mec="k", label="waypoints")
    ax.set_aspect("equal")
    if workspace is not None:
        reach = workspace.outer_radius * 1.08
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
    else:
        arms = [
            view.world(kinematics.link_points(result.joint_positions[i])) for i, _, _ in instants
        ]
        view.limits(ax, np.vstack([path, ee, *arms, np.zeros((1, 2))]))
    ax.set_xlabel(view.labels[0])
    ax.set_ylabel(view.labels[1])
    ax.set_title("Initial, interim and final configurations")
    view.draw_axes(ax)
    place_legend(ax, locations=CORNERS, ncols=(1, 2), grow=grow)
    return fig


def _errors_mm(result):
    return (
        1e3 * np.linalg.norm(result.ee_position - result.reference, axis=1),
        1e3 * np.linalg.norm(result.ee_position - result.path, axis=1),
    )


def _position_legend_handles(task_coordinates):
    """plot_tracking's position legend: the line styles, then a color per coordinate."""
    from matplotlib.lines import Line2D

    styles = [
        Line2D([], [], color="0.3", label="end effector"),
        Line2D([], [], color="0.3", ls="--", lw=1, label="path p(t)"),
        Line2D([], [], color="0.3", lw=0.8, alpha=0.6, label="held knot x̄"),
    ]
    axes = [Line2D([], [], color=AXIS_COLORS[name], lw=3, label=name) for name in task_coordinates]
    return styles + axes


@_styled
def plot_tracking(rows, *, fig=None):
    """The report's Fig. 3: error, end-effector position and joint angles, one row per run.

    Args:
        rows: a list of (title, SimulationResult), e.g. R = I and R = 0.1 I.
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(15, 4 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), 3, sharex=True, sharey="col", squeeze=False)
    letters = iter("abcdefghijkl")
    legends = []
    for (title, result), (ax_error, ax_position, ax_joints) in zip(rows, axes, strict=True):
        t = result.time
        to_reference, to_path = _errors_mm(result)
        ax_error.plot(t, to_reference, color=REFERENCE_COLOR, label="to the held knot |x − x̄|")
        ax_error.plot(t, to_path, color=PATH_COLOR, label="to the path |x − p(t)|")
        ax_error.set_ylabel("displacement error (mm)")
        ax_error.set_title(f"({next(letters)}) displacement error, {title}")

        for axis, name in enumerate(result.task_coordinates):
            color = AXIS_COLORS[name]
            ax_position.plot(t, result.ee_position[:, axis], color=color)
            ax_position.plot(t, result.path[:, axis], "--", color=color, lw=1, alpha=0.8)
            ax_position.plot(
                t,
                result.reference[:, axis],
                color=color,
                lw=0.8,
                alpha=0.6,
                drawstyle="steps-post",
            )
        ax_position.set_ylabel("end-effector position (m)")
        ax_position.set_title(f"({next(letters)}) end-effector position, {title}")

        for joint in range(result.joint_positions.shape[1]):
            ax_joints.plot(t, result.joint_positions[:, joint], label=f"θ{joint + 1}")
        ax_joints.set_ylabel("joint angle (rad)")
        ax_joints.set_title(f"({next(letters)}) joint angles, {title}")
        handles = _position_legend_handles(result.task_coordinates)
        legends += [
            (ax_error, {}),
            (ax_position, {"handles": handles, "ncols": (2, 1, len(handles))}),
            (ax_joints, {"ncols": (1, result.joint_positions.shape[1])}),
        ]
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    _place_legends(fig, legends)
    return fig


@_styled
def plot_uncertainty(nominal, mismatched, *, labels=("nominal arm", "mismatched arm"), fig=None):
    """Nominal against mismatched links: error against time, and the paths in the plane.

    Args:
        nominal: the SimulationResult with the plant equal to the model.
        mismatched: the SimulationResult with other plant link lengths.
        labels: legend labels of the two runs.
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(10, 8.5), layout="constrained")
    ax_error, ax_plane = fig.subplots(2, 1, height_ratios=(1.3, 1))
    runs = zip((nominal, mismatched), labels, ("tab:blue", "tab:red"), strict=True)
    view = TaskView(nominal.task_coordinates)
    for result, label, color in runs:
        to_reference, to_path = _errors_mm(result)
        final = result.metrics()["final_error"] * 1e3
        ax_error.plot(
            result.time, to_path, color=color, label=f"{label}: to the path (final {final:.1f} mm)"
        )
        ax_error.plot(
            result.time, to_reference, ":", color=color, label=f"{label}: to the held knot"
        )
        ee = view.task(result.ee_position)
        ax_plane.plot(ee[:, 0], ee[:, 1], color=color, label=label)
    ax_error.set_yscale("log")
    ax_error.set_ylim(bottom=0.1)
    ax_error.set_xlabel("time (s)")
    ax_error.set_ylabel("displacement error (mm)")
    ax_error.set_title("(a) tracking error (log scale)")
    path = view.task(nominal.path)
    ax_plane.plot(path[:, 0], path[:, 1], "--", color=PATH_COLOR, label="path")
    ax_plane.plot(*path[0], "s", color=PATH_COLOR, mec="k", ms=9, label="start x0")
    ax_plane.plot(*view.task(nominal.goal)[0], "*", color=PATH_COLOR, mec="k", ms=14, label="goal")
    ax_plane.set_aspect("equal")
    ax_plane.set_xlabel(view.labels[0])
    ax_plane.set_ylabel(view.labels[1])
    ax_plane.set_title("(b) end-effector path in the plane")
    _place_legends(
        fig,
        [
            (ax_error, {"locations": ("lower center", *LEGEND_LOCATIONS)}),
            (ax_plane, {"locations": ("lower left", *LEGEND_LOCATIONS)}),
        ],
    )
    return fig


@_styled
def plot_workspace(kinematics, workspace, *, home_bend, ax=None):
    """The shipped 2R's workspace: the ring |p| ∈ [r(π − δθ), r(δθ)], and the arm at home.

    Args:
        kinematics: the 2R's ArmKinematics.
        workspace: its Workspace (rr_arm.kinematics.rr_workspace).
        home_bend: δθ (rad).
    """
    grow = ax is None
    fig, ax = _new_axes(ax, (5.5, 5.5))
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    ring = workspace
    ax.fill(
        np.concatenate(
            [ring.outer_radius * np.cos(angles), ring.inner_radius * np.cos(angles[::-1])]
        ),
        np.concatenate(
            [ring.outer_radius * np.sin(angles), ring.inner_radius * np.sin(angles[::-1])]
        ),
        color="tab:green",
        alpha=0.15,
        label="reachable with δθ ≤ θ2 ≤ π − δθ",
    )
    draw_workspace(ax, ring)
    draw_arm(
        ax,
        kinematics,
        kinematics.home_joint_positions,
        color="tab:blue",
        label="home pose θ1 = θ2 = δθ",
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Constrained workspace, δθ = {home_bend:g} rad")
    place_legend(ax, locations=CORNERS, grow=grow)
    return fig


@_styled
def plot_time_scaling(*, fig=None):
    """The quintic time scaling s(τ), ṡ(τ) and s̈(τ)."""
    from rr_arm.trajectory import quintic_time_scaling

    if fig is None:
        fig = _pyplot().figure(figsize=(12, 3.5), layout="constrained")
    tau = np.linspace(0.0, 1.0, 201)
    axes = fig.subplots(1, 3, sharex=True)
    for ax, values, label in zip(
        axes, quintic_time_scaling(tau), ("s", "ds/dτ", "d²s/dτ²"), strict=True
    ):
        ax.plot(tau, values)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xlabel("τ = t / T")
        ax.set_ylabel(label)
        ax.set_title(label)
    return fig


@_styled
def plot_gains(schedule, *, ax=None):
    """The entries of the per-knot gain K (n×m) against knot time (rad/s per m).

    Args:
        schedule: a KnotSchedule (e.g. ``closed_loop.controller.schedule``).
    """
    fig, ax = _new_axes(ax, (8, 4))
    _, n, m = schedule.gains.shape
    for i in range(n):
        for j in range(m):
            ax.plot(schedule.times, schedule.gains[:, i, j], ".-", label=f"K[{i + 1},{j + 1}]")
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("gain entry (rad/s per m)")
    ax.set_title("Per-knot LQR gains")
    place_legend(ax, ncols=(4, 2, 1))
    return fig


def _box_distance(box, points):
    """The distance from each point (display, k×2) to the Bbox ``box`` (0 inside it)."""
    dx = np.maximum(np.maximum(box.x0 - points[:, 0], points[:, 0] - box.x1), 0.0)
    dy = np.maximum(np.maximum(box.y0 - points[:, 1], points[:, 1] - box.y1), 0.0)
    return np.hypot(dx, dy)


def _label_points(ax, points, texts, *, fontsize, marker_size):
    """Writes each text beside its point (data, k×2), clear of every other label and the curve.

    Each label takes the first free spot on rings around its point (the
    points in the most crowded places first), preferring the same side of
    the polyline through the points for all: inside the axes, off the
    polyline, the markers, the other labels and their leader lines, and
    nearer its own point than any other. A label away from its point gets a
    leader line.

    Returns:
        True, or False (and nothing drawn) when some label found no free spot.
    """
    from matplotlib.path import Path
    from matplotlib.transforms import Bbox

    root = _root_figure(ax)
    root.draw_without_rendering()
    to_pixels = root.dpi / 72.0
    pixels = ax.transData.transform(np.asarray(points, dtype=float))
    sizes = []
    for text in texts:
        probe = ax.text(0.0, 0.0, text, fontsize=fontsize)
        extent = probe.get_window_extent()
        probe.remove()
        sizes.append((extent.width, extent.height))
    clearance = 1.5 * to_pixels
    marker_radius = (0.5 * marker_size + 1.0) * to_pixels
    leader_from = 6.0 * to_pixels  # labels farther out than this get a leader line
    inside = ax.bbox.padded(-2.0 * to_pixels)
    curve = Path(pixels)
    count = len(pixels)
    gaps = [
        np.min(np.delete(np.linalg.norm(pixels - p, axis=1), i), initial=np.inf)
        for i, p in enumerate(pixels)
    ]
    turns = np.radians([0, 25, -25, 50, -50, 180, 155, -155, 130, -130, 75, -75, 105, -105])
    radii = np.array([4.0, 8.0, 12.0, 16.0, 22.0, 30.0, 40.0, 52.0]) * to_pixels
    placed, leaders, chosen = [], [], {}
    for i in np.argsort(gaps, kind="stable"):
        width, height = sizes[i]
        tangent = pixels[min(i + 1, count - 1)] - pixels[max(i - 1, 0)]
        if not np.any(tangent):
            tangent = np.array([1.0, 0.0])
        normal = np.array([-tangent[1], tangent[0]])
        if normal[1] < 0 or (normal[1] == 0 and normal[0] < 0):
            normal = -normal  # the side above the curve, for every label
        facing = np.arctan2(normal[1], normal[0])
        others = np.delete(pixels, i, axis=0)
        found = None
        for radius in radii:
            for turn in turns:
                c, s = np.cos(facing + turn), np.sin(facing + turn)
                anchor = pixels[i] + radius * np.array([c, s])
                ha = "left" if c > 0.3 else "right" if c < -0.3 else "center"
                va = "bottom" if s > 0.3 else "top" if s < -0.3 else "center"
                x0 = anchor[0] - {"left": 0.0, "center": 0.5, "right": 1.0}[ha] * width
                y0 = anchor[1] - {"bottom": 0.0, "center": 0.5, "top": 1.0}[va] * height
                box = Bbox.from_bounds(x0, y0, width, height)
                padded = box.padded(clearance)
                if not (
                    padded.x0 >= inside.x0
                    and padded.x1 <= inside.x1
                    and padded.y0 >= inside.y0
                    and padded.y1 <= inside.y1
                ):
                    continue
                own = _box_distance(box, pixels[i : i + 1])[0]
                if len(others) and _box_distance(box, others).min() <= own + to_pixels:
                    continue  # nearer another point than its own: ambiguous
                if curve.intersects_bbox(padded, filled=False):
                    continue
                if np.any(_box_distance(padded, pixels) <= marker_radius):
                    continue
                if any(padded.overlaps(other) for other in placed):
                    continue
                if any(leader.intersects_bbox(padded, filled=False) for leader in leaders):
                    continue
                leader = None
                if radius > leader_from:
                    end = np.clip(pixels[i], [box.x0, box.y0], [box.x1, box.y1])
                    direction = (end - pixels[i]) / max(np.linalg.norm(end - pixels[i]), 1e-9)
                    leader = Path([pixels[i] + marker_radius * direction, end])
                    if curve.intersects_path(leader, filled=False) or any(
                        leader.intersects_bbox(other, filled=False) for other in placed
                    ):
                        continue
                found = (box, leader, radius * np.array([c, s]) / to_pixels, ha, va)
                break
            if found:
                break
        if found is None:
            return False
        box, leader, offset, ha, va = found
        placed.append(box.padded(clearance))
        if leader is not None:
            leaders.append(leader)
        chosen[i] = (offset, ha, va, leader is not None)
    leader_style = {
        "arrowstyle": "-",
        "color": "0.35",
        "lw": 0.7,
        "shrinkA": 1.0,
        "shrinkB": 0.5 * marker_size + 1.0,
    }
    for i, (offset, ha, va, has_leader) in chosen.items():
        ax.annotate(
            texts[i],
            tuple(points[i]),
            xytext=tuple(offset),
            textcoords="offset points",
            ha=ha,
            va=va,
            fontsize=fontsize,
            arrowprops=leader_style if has_leader else None,
        )
    return True


@_styled
def plot_tradeoff(rows, *, x="control_effort", y="rms_error_to_path", label="R", ax=None):
    """Tracking error against effort, one point per run, labelled (a Pareto curve).

    Each point is labelled beside it where the labels fit without touching
    each other, the curve or the axes' edges; otherwise the points take
    colors from a sequence and a legend names them.

    Args:
        rows: dicts holding the ``x`` and ``y`` metrics (as metrics() gives)
            and a ``label`` entry.
    """
    import matplotlib

    grow = ax is None
    fig, ax = _new_axes(ax, (7, 5))
    xs = [row[x] for row in rows]
    ys = [row[y] * 1e3 for row in rows]
    marker_size = matplotlib.rcParams["lines.markersize"]
    (curve,) = ax.plot(xs, ys, "o-", ms=marker_size)
    ax.margins(0.1)
    ax.set_xlabel({"control_effort": "control effort ∫|u|² dt (rad²/s)"}.get(x, x))
    ax.set_ylabel(f"{y.replace('_', ' ')} (mm)")
    ax.set_title("Tracking error against control effort")
    texts = [f"{label} = {row[label]:g}" for row in rows]
    fontsize = matplotlib.rcParams["legend.fontsize"]  # labels as large as legend text
    if not _label_points(
        ax, np.column_stack([xs, ys]), texts, fontsize=fontsize, marker_size=marker_size
    ):
        curve.set(color="0.6", marker="")
        colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, len(rows)))
        for xi, yi, text, color in zip(xs, ys, texts, colors, strict=True):
            ax.plot(xi, yi, "o", color=color, mec="k", ms=marker_size + 1, label=text)
        place_legend(ax, ncols=(1, 2), grow=grow)
    return fig


@_styled
def plot_closed_loop_rates(rates_by_label, knot_times, *, knot_period, ax=None):
    """The closed-loop rates at each knot (1/s), slow and fast mode, per run."""
    fig, ax = _new_axes(ax, (10, 4))
    for (label, rates), color in zip(
        rates_by_label.items(),
        _pyplot().rcParams["axes.prop_cycle"].by_key()["color"],
        strict=False,
    ):
        ax.plot(knot_times, rates[:, 0], "-", color=color, label=f"{label}: slow mode")
        ax.plot(knot_times, rates[:, -1], "--", color=color, label=f"{label}: fast mode")
    ax.axhline(1.0 / knot_period, color="k", lw=0.8, ls=":", label="1 / knot period")
    ax.set_yscale("log")
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("closed-loop rate (1/s)")
    ax.set_title("How fast the arm closes on each held knot")
    ax.grid(True, which="both")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


@_styled
def plot_final_error_histogram(final_errors, *, bins=20, ax=None):
    """A histogram of final errors (m), drawn in mm."""
    fig, ax = _new_axes(ax, (7, 4))
    ax.hist(np.asarray(final_errors) * 1e3, bins=bins, color="tab:blue", edgecolor="k")
    ax.set_xlabel("final error at the end of the run (mm)")
    ax.set_ylabel("runs")
    ax.set_title(f"Final errors of {len(final_errors)} runs")
    ax.yaxis.get_major_locator().set_params(integer=True)
    return fig


@_styled
def plot_commands(results_by_label, *, ax=None):
    """The joint-velocity command norm |u(t)| (rad/s) of several runs."""
    fig, ax = _new_axes(ax, (9, 4))
    for label, result in results_by_label.items():
        ax.plot(result.time, np.linalg.norm(result.joint_velocity_commands, axis=1), label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|u| (rad/s)")
    ax.set_title("Joint-velocity command")
    place_legend(ax)
    return fig


@_styled
def plot_metrics_against(
    values, rows_by_label, *, xlabel, keys=("rms_error_to_path", "final_error"), fig=None
):
    """Metrics (drawn in mm) against a swept parameter, one panel per metric.

    Args:
        values: the swept parameter's values.
        rows_by_label: {label: [metrics dict per value]}.
        xlabel: the parameter's name and unit.
        keys: metrics() keys to draw, each in metres.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(6 * len(keys), 4), layout="constrained")
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, key in zip(axes, keys, strict=True):
        for label, rows in rows_by_label.items():
            ax.plot(values, [row[key] * 1e3 for row in rows], "o-", label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{key.replace('_', ' ')} (mm)")
    _place_legends(fig, [(ax, {}) for ax in axes])
    return fig


@_styled
def plot_dynamic(rows, *, fig=None):
    """Kinematic against dynamic arm: error to the path, and how far the two tips part.

    Args:
        rows: a list of (title, kinematic SimulationResult, dynamic SimulationResult).
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(6.5 * len(rows), 7.5), layout="constrained")
    axes = fig.subplots(2, len(rows), sharex=True, sharey="row", squeeze=False)
    letters = iter("abcdefgh")
    for column, (title, kinematic, dynamic) in enumerate(rows):
        ax_error, ax_gap = axes[0, column], axes[1, column]
        for result, label, style in (
            (kinematic, "kinematic arm", "-"),
            (dynamic, "dynamic arm", "--"),
        ):
            _, to_path = _errors_mm(result)
            ax_error.plot(result.time, to_path, style, label=label)
        ax_error.set_ylabel("error to the path |x − p(t)| (mm)")
        ax_error.set_title(f"({next(letters)}) tracking error, {title}")
        gap = 1e3 * np.linalg.norm(dynamic.ee_position - kinematic.ee_position, axis=1)
        ax_gap.plot(kinematic.time, gap, color="tab:red")
        ax_gap.set_ylabel("dynamic tip − kinematic tip (mm)")
        ax_gap.set_xlabel("time (s)")
        ax_gap.set_title(f"({next(letters)}) what the torque loop costs, {title}")
    _place_legends(fig, [(ax, {}) for ax in axes[0]])
    return fig


@_styled
def plot_delay_boundary(rows, *, predicted, ax=None):
    """Swept (control period, delay) cases against the predicted largest stable delay.

    Args:
        rows: sweep rows with ``controller.control_period``, ``sensor.delay``
            and ``final_error`` (m).
        predicted: {label: (control periods, largest stable delays)} (s), each
            drawn as a line.
    """
    fig, ax = _new_axes(ax, (8, 4.5))
    periods = np.array([row["controller.control_period"] for row in rows]) * 1e3
    delays = np.array([row["sensor.delay"] for row in rows])
    errors = np.array([row["final_error"] for row in rows]) * 1e3
    points = ax.scatter(
        delays,
        periods,
        c=np.log10(np.maximum(errors, 1e-3)),
        cmap="viridis",
        s=60,
        edgecolor="k",
        zorder=3,
    )
    colorbar = fig.colorbar(points, ax=ax)
    colorbar.set_label("log10 final error (mm)")
    for (label, (line_periods, line_delays)), style in zip(
        predicted.items(), ("-", "--", ":"), strict=False
    ):
        ax.plot(line_delays, np.asarray(line_periods) * 1e3, style, color="tab:red", label=label)
    ax.set_xlabel("sensor delay d (s)")
    ax.set_ylabel("control period T (ms)")
    ax.set_title("Final error, and the predicted stability boundary")
    place_legend(ax)
    return fig


@_styled
def plot_noise_response(sigmas, measured, predicted, *, ax=None):
    """The tip's error deviation while the goal is held against the measurement noise σ.

    Args:
        sigmas: the noise standard deviations (m).
        measured: the tip's deviation from the goal per σ (m).
        predicted: {label: deviations per σ (m)}, drawn as lines.
    """
    fig, ax = _new_axes(ax, (7, 4))
    sigmas = np.asarray(sigmas) * 1e3
    ax.plot(sigmas, np.asarray(measured) * 1e3, "o", color="k", label="simulated", zorder=3)
    for (label, values), style in zip(predicted.items(), ("-", "--", ":"), strict=False):
        ax.plot(sigmas, np.asarray(values) * 1e3, style, label=label)
    ax.set_xlabel("measurement noise σ (mm)")
    ax.set_ylabel("tip deviation at the goal (mm)")
    ax.set_title("Noise through the sampled loop")
    place_legend(ax)
    return fig


@_styled
def plot_sweep(rows, variations):
    """A sweep's rows: the final errors' histogram for random draws, else the grid's trade-off.

    For a grid, the points are labelled by the first varied key's value (its
    first number, for a matrix such as controller.R).
    """
    if variations.random:
        return plot_final_error_histogram([row["final_error"] for row in rows])
    key = next(iter(variations.grid))
    name = key.rsplit(".", 1)[-1]
    labelled = [{**row, name: _first_number(row[key])} for row in rows]
    fig = plot_tradeoff(labelled, label=name)
    fig.axes[0].set_title(f"Tracking error against control effort, varying {key}")
    return fig


def _first_number(value):
    array = np.asarray(value, dtype=float)
    return float(array.ravel()[0]) if array.size else float("nan")
