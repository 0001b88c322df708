"""What the 2D tracker sees, drawn over the camera image (paper fig. 4). Pure (OpenCV).

``draw_overlay(image, obs)`` returns a BGR image with, when ``obs.debug`` holds the layers
(``Tracker2D.track(..., debug=True)``): the silhouette tinted, the colour-class pixels
(skin, shoes), the contour and its hot spots; and always the labelled parts (a filled
disc and box when tracked, a ring when predicted, the merged group, the name). It touches
only the pixels it draws (the silhouette's region of interest, the class pixels, the
markers), so it is cheap enough for a live preview. ``figure4(image, obs)`` tiles the six
stages side by side like the paper's figure: original, foreground, colour classes,
contour, hot spots, labelled parts.
"""

from __future__ import annotations

import cv2
import numpy as np

from .colour import SHOES, SKIN
from .types import PARTS, PartState, ViewObservation

# BGR
PART_COLOURS: tuple[tuple[int, int, int], ...] = (
    (255, 255, 255),  # head
    (60, 220, 60),  # l_hand
    (255, 140, 40),  # r_hand
    (40, 220, 255),  # l_foot
    (220, 80, 255),  # r_foot
)
CLASS_COLOURS = {SKIN: (0, 170, 255), SHOES: (255, 0, 200)}
SILHOUETTE_TINT = (70, 35, 0, 0)  # added to the silhouette (BGR, saturating)
CONTOUR_COLOUR = (0, 255, 255)
HOT_SPOT_COLOUR = (0, 0, 255)


def _silhouette_full(obs: ViewObservation) -> tuple[np.ndarray | None, tuple[int, int]]:
    """The coarse silhouette resized to pixels of its roi, and the roi's top-left pixel."""
    d = obs.debug
    if d is None or d.silhouette is None:
        return None, (0, 0)
    r0, r1, c0, c1 = d.roi
    s = d.step
    w, h = obs.size
    x0, y0 = c0 * s, r0 * s
    mw, mh = min((c1 - c0) * s, w - x0), min((r1 - r0) * s, h - y0)
    mask = cv2.resize(d.silhouette, ((c1 - c0) * s, (r1 - r0) * s),
                      interpolation=cv2.INTER_NEAREST)[:mh, :mw]
    return mask, (x0, y0)


def draw_silhouette(out: np.ndarray, obs: ViewObservation) -> None:
    mask, (x0, y0) = _silhouette_full(obs)
    if mask is None:
        return
    h, w = mask.shape
    roi = out[y0:y0 + h, x0:x0 + w]
    cv2.add(roi, SILHOUETTE_TINT, dst=roi, mask=mask)


def draw_class_pixels(out: np.ndarray, obs: ViewObservation) -> None:
    d = obs.debug
    if d is None or len(d.class_pixels) == 0:
        return
    xy = d.class_pixels.astype(np.intp)
    h, w = out.shape[:2]
    ok = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    for code, colour in CLASS_COLOURS.items():
        sel = ok & (d.class_codes == code)
        out[xy[sel, 1], xy[sel, 0]] = colour


def draw_contour(out: np.ndarray, obs: ViewObservation) -> None:
    d = obs.debug
    if d is None:
        return
    pts = [np.rint(c).astype(np.int32).reshape(-1, 1, 2) for c in d.contours if len(c)]
    if pts:
        cv2.polylines(out, pts, True, CONTOUR_COLOUR, 1, cv2.LINE_8)


def draw_hot_spots(out: np.ndarray, obs: ViewObservation, radius: int | None = None) -> None:
    r = radius or max(2, obs.size[0] // 160)
    for x, y in np.rint(obs.hot_spots).astype(int).tolist():
        cv2.circle(out, (x, y), r, HOT_SPOT_COLOUR, 1, cv2.LINE_AA)


def draw_parts(out: np.ndarray, obs: ViewObservation) -> None:
    scale = max(0.3, obs.size[0] / 1600.0)
    thick = 1 if obs.size[0] < 960 else 2
    for p, name in enumerate(PARTS):
        state = int(obs.states[p])
        if state == PartState.LOST:
            continue
        x, y = obs.centroids[p]
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        c = PART_COLOURS[p]
        pt = (int(round(x)), int(round(y)))
        r = max(2, int(round(np.sqrt(max(obs.areas[p], 4.0) / np.pi) * 0.5)))
        label = name
        if state == PartState.TRACKED:
            x0, y0, x1, y1 = obs.bboxes[p]
            if np.isfinite(x0):
                cv2.rectangle(out, (int(x0), int(y0)), (int(x1), int(y1)), c, 1)
            cv2.circle(out, pt, r, c, -1, cv2.LINE_AA)
        else:
            cv2.circle(out, pt, max(r, 3), c, 1, cv2.LINE_AA)
            label += "?"
        if obs.merged[p] >= 0:
            label += f" m{int(obs.merged[p])}"
        _label(out, label, (pt[0] + r + 2, pt[1] - r - 2), scale, c, thick)


def _label(out, text, org, scale, colour, thick) -> None:
    """Text on a dark box (plain 8-connected strokes: anti-aliased thick text is slow)."""
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    x, y = org
    cv2.rectangle(out, (x - 1, y - th - 1), (x + tw + 1, y + base), (0, 0, 0), -1)
    cv2.putText(out, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick, cv2.LINE_8)


def draw_status(out: np.ndarray, obs: ViewObservation, text: str = "") -> None:
    scale = max(0.35, obs.size[0] / 1400.0)
    status = (f"{'found' if obs.found else 'searching'}  "
              f"{100 * obs.fraction_analysed:.1f}% of pixels read")
    if text:
        status = f"{text}  {status}"
    _label(out, status, (4, int(14 * scale / 0.35)), scale, (255, 255, 255), 1)


def draw_overlay(image: np.ndarray, obs: ViewObservation, *, out: np.ndarray | None = None,
                 status: bool = True, text: str = "") -> np.ndarray:
    """The tracker's view of one frame over ``image`` (a copy unless ``out`` is given).

    ``out`` may be ``image`` itself to draw in place.
    """
    if out is None:
        out = image.copy()
    elif out is not image:
        np.copyto(out, image)
    draw_silhouette(out, obs)
    draw_class_pixels(out, obs)
    draw_contour(out, obs)
    draw_hot_spots(out, obs)
    draw_parts(out, obs)
    if status:
        draw_status(out, obs, text)
    return out


def figure4(image: np.ndarray, obs: ViewObservation) -> np.ndarray:
    """A 2 x 3 mosaic of the tracker's stages, like the paper's figure 4 (needs debug)."""
    h, w = image.shape[:2]
    black = np.zeros_like(image)
    fg = black.copy()
    mask, (x0, y0) = _silhouette_full(obs)
    if mask is not None:
        mh, mw = mask.shape
        fg[y0:y0 + mh, x0:x0 + mw][mask > 0] = 255
    classes = black.copy()
    draw_class_pixels(classes, obs)
    contour = black.copy()
    draw_contour(contour, obs)
    spots = contour.copy()
    draw_hot_spots(spots, obs, radius=max(3, w // 100))
    parts = image.copy()
    draw_parts(parts, obs)
    panels = [image, fg, classes, contour, spots, parts]
    names = ["(a) image", "(b) foreground", "(c) colour classes", "(d) contour",
             "(e) hot spots", "(f) labelled parts"]
    scale = max(0.35, w / 1400.0)
    tiles = []
    for img, name in zip(panels, names, strict=True):
        t = img.copy()
        _label(t, name, (4, h - 6), scale, (200, 200, 200), 1)
        tiles.append(t)
    return np.vstack([np.hstack(tiles[:3]), np.hstack(tiles[3:])])
