"""AprilTag (36h11) corner detection, plus sub-pixel edge refinement.

Two quad finders and decoders (`backend`):

* "aruco" (the default): OpenCV's aruco module (its AprilTag dictionaries).
* "apriltag": the AprilTag 3 C library's detector (Debian's python3-apriltag, `import apriltag`)
  on one thread, with its quad_decimate (`apriltag_decimate`): the black-white segmentation and
  the quad fit run on the image shrunk by that factor, the quads are snapped to the full-size
  gradients (refine_edges) and decoded at full size. Measured on the rendered 640x480 wrist
  views (bench_perception, README issue 18): at decimate 2 it detects in a whole frame in
  about 0.57 of aruco's time (the tracker's whole frame: 0.75), with the same tags facing the
  camera and the same corner accuracy after the edge refinement below, but it misses tags seen 66-71 deg off face-on (5 px wide at half
  size) that aruco finds; at decimate 1.5 it finds those but is no faster than aruco. Hence not
  the default. The library reports corners with the top-left pixel's corner at (0, 0) and in
  the order left-bottom, right-bottom, right-top, left-top of its y-up tag frame; they are
  shifted by -0.5 px and reordered to the convention below. Where `import apriltag` fails (e.g.
  a Noetic machine without the package) or the library lacks the family (36h10), aruco is used
  instead, with one warning.

Image coordinates are pixels with the centre of the top-left pixel at (0, 0) (OpenCV and
sensor_msgs/CameraInfo convention). Corners come in OpenCV's aruco order (top-left, top-right,
bottom-right, bottom-left of the tag image) and are the corners of the tag's black square.

Two things on top of either backend's corners:

* Plate outlines. A tag printed with a white margin on a dark body (the wrist tags) has a second
  quadrilateral, the plate's outer edge, that aruco can decode as the same id (its border test
  tolerates the 1.25-cell sampling) and may keep instead of the black square (the AprilTag
  library decodes only the black square, as its border test is strict). Each detection's
  polarity is checked (the black square is darker inside its edges than outside); a plate outline
  is mapped to its black square through the plate's known margin.
* Edge refinement. Each of the four edges is located to sub-pixel precision by intensity
  profiles across it (half-way crossing between the dark border and the white margin), a line is
  fitted to each edge and the corners are the intersections of neighbouring lines (as AprilTag's
  own edge refinement does). On 25-40 px tags this is several times more accurate than corner
  windows, which see too few pixels, and than the AprilTag library's own corners (0.095 ->
  0.023 px median corner error on the rendered wrist views: its edge snapping works on a
  quad fitted at half size). `refinement="subpix"` uses cv2.cornerSubPix instead.

* A decimated first pass for the aruco backend (`decimate`, as AprilTag's quad_decimate): aruco
  first runs on the image shrunk by `decimate`; only the windows around the quadrilaterals it
  finds there (decoded or not: a 25 px tag is too small to decode at half size, not to be seen
  as a quadrilateral) are searched at full resolution. When those windows cover most of the
  image (a cluttered view), the full image is searched as before.

Works with OpenCV 4.6 (cv2.aruco.detectMarkers) and >= 4.7 (cv2.aruco.ArucoDetector).
No ROS here.
"""
import logging
from dataclasses import dataclass
from typing import List, Optional, Sequence

import cv2
import numpy as np

FAMILIES = {"36h11": "DICT_APRILTAG_36h11", "25h9": "DICT_APRILTAG_25h9",
            "16h5": "DICT_APRILTAG_16h5", "36h10": "DICT_APRILTAG_36h10"}
APRILTAG_FAMILIES = {"36h11": "tag36h11", "25h9": "tag25h9", "16h5": "tag16h5"}
BACKENDS = ("apriltag", "aruco")
REFINEMENTS = ("edges", "subpix", "none")
# aruco's corner k (tl, tr, br, bl of the tag image, y down) is the AprilTag library's corner
# _APRILTAG_ORDER[k] (its lb, rb, rt, lt, named in its y-up tag frame)
_APRILTAG_ORDER = [1, 0, 3, 2]
TAG_CELLS = 8                      # black square of a 36h11 tag: 6 data cells + 2 border cells

# edge refinement sampling: _M profiles per edge (fractions _ALONG of it, corners left out) of
# _K samples across it; edge k runs from corner k to corner k+1
_M, _K = 24, 17
_ALONG = np.linspace(0.12, 0.88, _M)
_UNIT_OFFSETS = np.linspace(-1.0, 1.0, _K)
_EDGES = np.arange(4)
_NEXT, _PREV, _OPPOSITE = (_EDGES + 1) % 4, (_EDGES - 1) % 4, (_EDGES + 2) % 4


@dataclass
class TagDetection:
    """One detected tag: id, 4x2 corners (px, aruco order), mean edge contrast (grey levels),
    and whether the detector first found the plate outline (`from_plate`)."""
    tag_id: int
    corners: np.ndarray
    contrast: float = 0.0
    from_plate: bool = False
    refined: bool = False

    @property
    def aspect(self):
        """Foreshortening: smallest over largest singular value of the corners' spread (1 for a
        tag seen face-on, about the cosine of the viewing angle otherwise)."""
        c = self.corners - self.corners.mean(axis=0)
        ev = np.linalg.eigvalsh(c.T @ c)
        return float(np.sqrt(max(ev[0], 0.0) / max(ev[1], 1e-12)))

    @property
    def side_px(self):
        """Mean edge length, px."""
        c = self.corners
        return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))


class _Aruco:
    """cv2.aruco marker detection across the OpenCV 4.6 (functions) / >= 4.7 (ArucoDetector)
    APIs, with mutable parameters."""

    def __init__(self, family):
        self.dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[family]))
        self.params = _detector_parameters()
        self._detector = (cv2.aruco.ArucoDetector(self.dictionary, self.params)
                          if hasattr(cv2.aruco, "ArucoDetector") else None)

    def set(self, **values):
        changed = False
        for name, value in values.items():
            if getattr(self.params, name) != value:
                setattr(self.params, name, value)
                changed = True
        if changed and self._detector is not None:   # the new API copies its parameters
            self._detector.setDetectorParameters(self.params)

    def detect(self, gray):
        if self._detector is not None:
            return self._detector.detectMarkers(gray)
        return cv2.aruco.detectMarkers(gray, self.dictionary, parameters=self.params)


class _AprilTag:
    """The AprilTag 3 library's detector (python3-apriltag) on one thread; detect() gives
    [(id, 4x2 corners px in aruco order, pixel-centre convention)]."""

    def __init__(self, module, family, decimate, max_hamming):
        self._detector = module.apriltag(APRILTAG_FAMILIES[family], threads=1,
                                         maxhamming=int(max_hamming), decimate=float(decimate),
                                         blur=0.0, refine_edges=True)

    def detect(self, gray):
        found = self._detector.detect(np.ascontiguousarray(gray))
        return [(int(d["id"]), np.asarray(d["lb-rb-rt-lt"], dtype=np.float64)[_APRILTAG_ORDER]
                 - 0.5) for d in found]


def _import_apriltag():
    """The python3-apriltag module, or (None, why) when it cannot be used."""
    try:
        import apriltag
    except ImportError as e:
        return None, "import apriltag failed (%s)" % e
    if not hasattr(apriltag, "apriltag"):       # another package of that name (pip's apriltag)
        return None, "the apriltag module found (%s) is not the AprilTag 3 library's" % (
            getattr(apriltag, "__file__", "?"),)
    return apriltag, ""


def _detector_parameters():
    if hasattr(cv2.aruco, "DetectorParameters_create"):   # OpenCV < 4.7
        return cv2.aruco.DetectorParameters_create()
    return cv2.aruco.DetectorParameters()


def _homography_unit_square(corners):
    """Homography from the unit square ((0,0), (1,0), (1,1), (0,1)) to the 4 corners."""
    unit = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
    return cv2.getPerspectiveTransform(unit, corners.astype(np.float32))


def _map(h, pts):
    p = np.c_[pts, np.ones(len(pts))] @ h.T
    return p[:, :2] / p[:, 2:3]


def _sample(gray_f, pts):
    """Bilinear intensity at Nx2 points (px); points outside the image read as NaN."""
    pts = np.asarray(pts, dtype=np.float32).reshape(-1, 1, 2)
    out = cv2.remap(gray_f, pts[:, :, 0], pts[:, :, 1], cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    return out.reshape(-1)


def refine_edges(gray_f, corners, max_shift_px=None):
    """Sub-pixel corners of a dark square on a bright surround, from lines fitted to its edges.

    Returns (corners, inside, outside): corners 4x2 px in the same order, or None when an edge
    cannot be located or the fit moves a corner by more than max_shift_px (default half a tag
    cell); inside / outside: mean grey level just inside / outside the input quad's edges (the
    polarity and contrast of the quad).

    Each edge is sampled by intensity profiles across it, reaching at most 0.8 of a tag cell to
    either side (so they stay inside the black border and the white margin, also on a
    foreshortened tag); the edge point of a profile is where it first crosses half-way between
    its darkest and brightest values going outwards."""
    c = np.asarray(corners, dtype=np.float64)
    centre = c.mean(axis=0)
    nxt = c[_NEXT]
    d = nxt - c
    length = np.sqrt((d * d).sum(axis=1))
    if length.min() < 4.0:
        return None, float("nan"), float("nan")
    u = d / length[:, None]
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    mid_pts = 0.5 * (c + nxt)
    n *= np.sign((n * (mid_pts - centre)).sum(axis=1))[:, None]     # outwards
    # width of the square across each edge: distance to the opposite edge's midpoint
    width = np.abs((n * (mid_pts - mid_pts[_OPPOSITE])).sum(axis=1))
    reach = np.clip(0.8 * width / TAG_CELLS, 0.75, 4.0)           # px, per edge
    offsets = reach[:, None] * _UNIT_OFFSETS[None, :]             # 4 x K
    base = c[:, None, :] + _ALONG[None, :, None] * d[:, None, :]  # 4 x M x 2
    pts = base[:, :, None, :] + offsets[:, None, :, None] * n[:, None, None, :]
    prof = _sample(gray_f, pts.reshape(-1, 2)).reshape(4, _M, _K)
    half_k = _K // 2
    if np.isnan(prof).any():                    # near the patch border: NaN-aware statistics
        with np.errstate(all="ignore"):
            inside = float(np.nanmean(prof[:, :, :half_k]))
            outside = float(np.nanmean(prof[:, :, half_k + 1:]))
            lo, hi = np.nanmin(prof, axis=2), np.nanmax(prof, axis=2)     # 4 x M
    else:
        inside = float(prof[:, :, :half_k].mean())
        outside = float(prof[:, :, half_k + 1:].mean())
        lo, hi = prof.min(axis=2), prof.max(axis=2)
    if not outside > inside:
        return None, inside, outside
    # edge point of each profile: first half-way crossing going outwards (dark -> bright)
    good = hi - lo > 20.0                        # False where NaN
    half = 0.5 * (lo + hi)
    idx = np.argmax(prof >= half[:, :, None], axis=2)
    good &= idx > 0
    idx = np.maximum(idx, 1)
    rows, cols = np.indices(idx.shape)
    i0, i1 = prof[rows, cols, idx - 1], prof[rows, cols, idx]
    with np.errstate(all="ignore"):
        frac = (half - i0) / np.maximum(i1 - i0, 1e-6)
    o = offsets[rows, idx - 1] + frac * (offsets[:, 1] - offsets[:, 0])[:, None]   # 4 x M, px
    edge = base + o[:, :, None] * n[:, None, :]                                    # 4 x M x 2
    weight = good.astype(np.float64)
    if weight.sum(axis=1).min() < 6:
        return None, inside, outside
    edge[~good] = 0.0
    # total least squares line per edge (weighted), then one round of outlier rejection
    for _ in range(2):
        wsum = weight.sum(axis=1)
        p0 = (weight[:, :, None] * edge).sum(axis=1) / wsum[:, None]          # 4 x 2
        r = edge - p0[:, None, :]
        sxx = (weight * r[:, :, 0] ** 2).sum(axis=1)
        syy = (weight * r[:, :, 1] ** 2).sum(axis=1)
        sxy = (weight * r[:, :, 0] * r[:, :, 1]).sum(axis=1)
        theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)                # principal direction
        direction = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        resid = np.abs(r[:, :, 0] * -direction[:, 1:2] + r[:, :, 1] * direction[:, 0:1])
        used = weight > 0
        med = np.sort(np.where(used, resid, np.inf), axis=1)[
            _EDGES, (wsum // 2).astype(int)]                           # median of the used points
        keep = good & (resid < np.maximum(0.3, 3.0 * med)[:, None])
        if np.array_equal(keep, used) or keep.sum(axis=1).min() < 6:
            break
        weight = keep.astype(np.float64)
    # corner k = intersection of the lines of edges k-1 and k
    p1, d1, p2, d2 = p0[_PREV], direction[_PREV], p0, direction
    det = d1[:, 0] * -d2[:, 1] + d2[:, 0] * d1[:, 1]
    if np.abs(det).min() < 1e-6:
        return None, inside, outside
    diff = p2 - p1
    t = (diff[:, 0] * -d2[:, 1] + d2[:, 0] * diff[:, 1]) / det
    out = p1 + t[:, None] * d1
    limit = max_shift_px if max_shift_px is not None else max(1.5, 0.5 * length.mean() / TAG_CELLS)
    if np.abs(out - c).max() > limit:
        return None, inside, outside
    return out, inside, outside


_fallback_warned = False


def _warn_fallback(logger, why):
    """One warning per process that the aruco backend replaces the AprilTag library."""
    global _fallback_warned
    if _fallback_warned:
        return
    _fallback_warned = True
    (logger if logger is not None else logging.getLogger(__name__)).warning(
        "tag detector: %s; using OpenCV's aruco instead (install python3-apriltag for the "
        "faster AprilTag backend)" % why)


class TagDetector:
    """Finds the black-square corners of AprilTags of one family.

    ids: tag ids to report (others are ignored). family: 36h11 (default), 25h9, 16h5, 36h10.
    plate_margin_cells: white margin around the black square in tag cells (1 for the wrist
        plates: 10 x 10 cells in all); used to map a detected plate outline to its black square.
    refinement: "edges" (default), "subpix" (cv2.cornerSubPix) or "none".
    min_side_px: smaller detections are dropped (their corners are too imprecise), px.
    min_contrast: grey-level difference across the edges below which a detection is dropped.
    min_aspect: detections more foreshortened than this (see TagDetection.aspect; 0.3 is about
        72 deg from face-on) are dropped: their corners are unreliable and add little.
    border_px: detections with a corner closer than this to the image border are dropped (a
        tag cut by the border has no reliable corners), px.
    threshold_windows_px: (smallest, largest) window of aruco's adaptive thresholding, tried in
        steps of 10 px; (5, 15) finds the same tags as aruco's (3, 23) on 20-60 px tags in ~20%
        less time (aruco backend only).
    decimate: shrink factor of the aruco backend's first pass on large images (1 = none; see
        the module doc).
    backend: "aruco" (OpenCV) or "apriltag" (the AprilTag 3 library), which falls back to
        "aruco" with one warning where the library is missing (see the module doc). The one in
        use is `self.backend`.
    apriltag_decimate: the AprilTag library's quad_decimate (1 = full size .. 4).
    max_hamming: bit errors the AprilTag library corrects (0 .. 2; aruco: its own default).
    logger: logging.Logger-like for the fallback warning.
    With refinement "edges", a detection whose edges cannot be fitted is dropped too.
    """

    def __init__(self, ids: Sequence[int], family="36h11", plate_margin_cells=1.0,
                 refinement="edges", min_side_px=10.0, min_contrast=30.0, min_aspect=0.3,
                 border_px=3.0, threshold_windows_px=(5, 15), decimate=1, backend="aruco",
                 apriltag_decimate=2.0, max_hamming=1, logger=None):
        if family not in FAMILIES:
            raise ValueError("unknown tag family %r (known: %s)" % (family, ", ".join(FAMILIES)))
        if refinement not in REFINEMENTS:
            raise ValueError("refinement must be one of %s, got %r" % (REFINEMENTS, refinement))
        if backend not in BACKENDS:
            raise ValueError("backend must be one of %s, got %r" % (BACKENDS, backend))
        if not 1.0 <= float(apriltag_decimate) <= 4.0:
            raise ValueError("apriltag_decimate must be in [1, 4], got %r" % (apriltag_decimate,))
        if int(max_hamming) not in (0, 1, 2):
            raise ValueError("max_hamming must be 0, 1 or 2, got %r" % (max_hamming,))
        if plate_margin_cells < 0:
            raise ValueError("plate_margin_cells must be >= 0")
        win_lo, win_hi = (int(v) for v in threshold_windows_px)
        if not 3 <= win_lo <= win_hi:
            raise ValueError("threshold_windows_px must be (min, max) with 3 <= min <= max, got %s"
                             % (threshold_windows_px,))
        if not 1 <= int(decimate) <= 4:
            raise ValueError("decimate must be 1 (none) .. 4, got %r" % (decimate,))
        self.decimate = int(decimate)
        self.ids = frozenset(int(i) for i in ids)
        self.family = family
        self.refinement = refinement
        self.min_side_px = float(min_side_px)
        self.min_contrast = float(min_contrast)
        self.min_aspect = float(min_aspect)
        self.border_px = float(border_px)
        cells = TAG_CELLS + 2.0 * plate_margin_cells
        self._plate_inner = plate_margin_cells / cells if plate_margin_cells > 0 else None
        self._apriltag = None
        if backend == "apriltag":
            module, why = _import_apriltag()
            if module is not None and family not in APRILTAG_FAMILIES:
                module, why = None, "the AprilTag library has no family %s" % family
            if module is None:
                _warn_fallback(logger, why)
            else:
                self._apriltag = _AprilTag(module, family, apriltag_decimate, max_hamming)
        self.backend = "apriltag" if self._apriltag is not None else "aruco"
        self._aruco = _Aruco(family) if self._apriltag is None else None
        if self._aruco is not None:
            # corners are refined here; keep nested candidates (plate outline and black square
            # are ~10% apart) instead of letting aruco merge them
            self._aruco.set(cornerRefinementMethod=cv2.aruco.CORNER_REFINE_NONE,
                            minMarkerDistanceRate=0.02, adaptiveThreshWinSizeMin=win_lo,
                            adaptiveThreshWinSizeMax=win_hi, adaptiveThreshWinSizeStep=10)

    def detect(self, gray, roi=None, offset=(0, 0), image_size=None) -> List[TagDetection]:
        """Tags in a uint8 grey image (HxW). Returns one detection per wanted id (the strongest),
        corners in full-image pixels.

        roi: (x0, y0, x1, y1) px, search only inside this window of `gray`.
        offset, image_size: `gray` is itself a crop whose top-left pixel is at `offset` (x, y) in
            a full image of `image_size` (width, height) px (default: gray is the full image);
            corners are returned, and the border test done, in full-image pixels."""
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError("detect() needs a HxW uint8 grey image")
        x0 = y0 = 0
        view = gray
        if roi is not None:
            x0, y0, x1, y1 = [int(v) for v in roi]
            view = gray[y0:y1, x0:x1]
        if view.size == 0:
            return []
        ox, oy = int(offset[0]), int(offset[1])
        if image_size is None:
            image_size = (gray.shape[1] + ox, gray.shape[0] + oy)
        found = {}
        windows = (self._first_pass(view) if self.decimate > 1 and self._aruco is not None
                   else None)
        for wx0, wy0, wx1, wy1 in (windows if windows is not None
                                   else [(0, 0, view.shape[1], view.shape[0])]):
            self._search(gray, view[wy0:wy1, wx0:wx1], (x0 + wx0, y0 + wy0), (ox, oy),
                         image_size, found)
        return [found[i] for i in sorted(found)]

    # a window grows by this fraction of the quad's size and this many px on each side
    _WINDOW_GROW, _WINDOW_PAD = 0.5, 8
    _WINDOW_MAX_AREA = 0.4        # windows covering more of the image: search the whole image

    def _first_pass(self, view):
        """Full-resolution windows (x0, y0, x1, y1 px in `view`) around every quadrilateral
        aruco finds in `view` shrunk by `decimate`, merged where they overlap; [] when it finds
        none; None when the view is small or the windows cover most of it (search it all)."""
        d = self.decimate
        h, w = view.shape
        if min(h, w) < 160 * d // 2:
            return None
        small = cv2.resize(view, (w // d, h // d), interpolation=cv2.INTER_AREA)
        self._aruco.set(minMarkerPerimeterRate=min(
            1.0, 4.0 * self.min_side_px / d / max(small.shape) * 0.9))
        corners, _, rejected = self._aruco.detect(small)
        boxes = []
        for quad in list(corners) + list(rejected):
            q = (quad.reshape(4, 2).astype(np.float64) + 0.5) * d - 0.5
            grow = self._WINDOW_GROW * np.ptp(q, axis=0).max() + self._WINDOW_PAD
            lo = np.maximum(np.floor(q.min(axis=0) - grow), 0).astype(int)
            hi = np.minimum(np.ceil(q.max(axis=0) + grow), [w, h]).astype(int)
            boxes.append([lo[0], lo[1], hi[0], hi[1]])
        merged = []
        for b in sorted(boxes):
            for m in merged:
                if b[0] <= m[2] and m[0] <= b[2] and b[1] <= m[3] and m[1] <= b[3]:
                    m[:] = [min(m[0], b[0]), min(m[1], b[1]), max(m[2], b[2]), max(m[3], b[3])]
                    break
            else:
                merged.append(b)
        if sum((b[2] - b[0]) * (b[3] - b[1]) for b in merged) > self._WINDOW_MAX_AREA * h * w:
            return None
        return [tuple(b) for b in merged]

    def _search(self, gray, view, at, offset, image_size, found):
        """The backend in `view` (a window of `gray` whose top-left pixel is `at` (x, y) in
        `gray`); the wanted ids' black squares into `found` {id: the strongest}."""
        if view.size == 0:
            return
        for tag_id, quad in self._quads(view):
            if tag_id not in self.ids:
                continue
            det = self.square_of(gray, quad + at, tag_id, offset, image_size)
            if det is None:
                continue
            best = found.get(tag_id)
            if best is None or det.contrast > best.contrast:
                found[tag_id] = det

    def _quads(self, view):
        """[(id, 4x2 outline px in `view`, aruco order)] of every tag the backend decodes."""
        if self._apriltag is not None:
            return self._apriltag.detect(view)
        # aruco's size limits are relative to the image: keep the absolute minimum fixed
        self._aruco.set(minMarkerPerimeterRate=min(
            1.0, 4.0 * self.min_side_px / max(view.shape) * 0.9))
        corners, ids, _ = self._aruco.detect(view)
        if ids is None:
            return []
        return [(int(tag_id), quad.reshape(4, 2).astype(np.float64))
                for quad, tag_id in zip(corners, ids.ravel())]

    def square_of(self, gray, quad, tag_id, offset=(0, 0), image_size=None
                  ) -> Optional[TagDetection]:
        """The black square of the tag whose detected outline is `quad` (4x2 px in `gray`,
        aruco order): the outline itself or, if it is the plate's outer edge, the square one
        margin inside it; refined. None if the quad fails the contrast, size, border or
        refinement checks. offset / image_size as in detect(); the result is in full-image px."""
        quad = np.asarray(quad, dtype=np.float64).reshape(4, 2)
        h, w = gray.shape
        # work on a float patch around the quad (bilinear sampling with NaN outside the image)
        span = np.ptp(quad, axis=0).max()
        lo = np.maximum(np.floor(quad.min(axis=0) - 0.25 * span - 4).astype(int), 0)
        hi = np.minimum(np.ceil(quad.max(axis=0) + 0.25 * span + 4).astype(int), [w, h])
        gray_f = gray[lo[1]:hi[1], lo[0]:hi[0]].astype(np.float32)
        det = self._square_in_patch(gray_f, quad - lo, tag_id)
        if det is None:
            return None
        det.corners = det.corners + lo + np.asarray(offset, dtype=np.float64)
        full_w, full_h = image_size if image_size is not None else (w, h)
        b = self.border_px
        if (np.any(det.corners < b - 0.5)
                or np.any(det.corners > [full_w - 0.5 - b, full_h - 0.5 - b])):
            return None
        return det

    def _square_in_patch(self, gray_f, quad, tag_id):
        refined, inside, outside = refine_edges(gray_f, quad)
        from_plate = False
        if not outside > inside and self._plate_inner is not None:
            # bright inside: a plate outline, whose black square starts one margin in
            h = _homography_unit_square(quad)
            m = self._plate_inner
            quad = _map(h, np.array([[m, m], [1 - m, m], [1 - m, 1 - m], [m, 1 - m]]))
            refined, inside, outside = refine_edges(gray_f, quad)
            from_plate = True
        contrast = outside - inside
        if not np.isfinite(contrast) or contrast < self.min_contrast:
            return None
        det = TagDetection(tag_id, quad, contrast, from_plate)
        if det.side_px < self.min_side_px or det.aspect < self.min_aspect:
            return None
        if self.refinement == "edges":
            if refined is None:
                return None
            det.corners, det.refined = refined, True
        elif self.refinement == "subpix":
            win = int(np.clip(det.side_px / TAG_CELLS / 2, 2, 5))
            pts = quad.astype(np.float32).reshape(-1, 1, 2)
            cv2.cornerSubPix(gray_f, pts, (win, win), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
            det.corners, det.refined = pts.reshape(4, 2).astype(np.float64), True
        return det
