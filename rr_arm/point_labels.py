"""Point labels that cover nothing: each beside its point, clear of the others and the curve.

``label_points`` writes the labels of a figure's marked points (a
tradeoff's R values, a sweep's cases) where they overlap no other label,
marker or the polyline through the points, with a leader line to a label
set away from its point.
"""

import numpy as np

from rr_arm.plot_layout import root_figure


def box_distance(box, points):
    """The distance from each point (display, k×2) to the Bbox ``box`` (0 inside it)."""
    dx = np.maximum(np.maximum(box.x0 - points[:, 0], points[:, 0] - box.x1), 0.0)
    dy = np.maximum(np.maximum(box.y0 - points[:, 1], points[:, 1] - box.y1), 0.0)
    return np.hypot(dx, dy)


def label_points(ax, points, texts, *, fontsize, marker_size):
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

    root = root_figure(ax)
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
                own = box_distance(box, pixels[i : i + 1])[0]
                if len(others) and box_distance(box, others).min() <= own + to_pixels:
                    continue  # nearer another point than its own: ambiguous
                if curve.intersects_bbox(padded, filled=False):
                    continue
                if np.any(box_distance(padded, pixels) <= marker_radius):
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
