"""Image regression: compare rendered frames with stored golden images.

A pixel differs when any channel differs by more than ``pixel_threshold`` (0-255). A
frame mismatches when the largest *connected region* of differing pixels (8-connected,
:func:`scipy.ndimage.label`) exceeds ``max_region`` of the image's pixels (a share,
0-1, at least ``MIN_REGION_PX`` pixels), or when more than ``tolerance`` of all its
pixels differ. Backends and anti-aliasing differ in scattered single pixels along edges
(EGL against OSMesa: regions of 1-2 pixels); one agent missing or a metre out of place
is one solid region of a hundred pixels and more at 640x360 (docs/rendering.md has the
figures). The verdict line reports both measures. A mismatch writes a diff image: the
golden frame dimmed, the differing pixels in red, the largest region in yellow.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import RenderError, place
from replay.files import atomic_output

PIXEL_THRESHOLD = 40
TOLERANCE = 0.001
MAX_REGION = 0.0001
MIN_REGION_PX = 6  # a region this small always passes (tiny images)
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class Verdict:
    name: str
    ok: bool
    share: float  # of pixels that differ
    message: str
    diff: Path | None = None
    region: int = 0  # pixels in the largest connected region of differing pixels


@dataclass(frozen=True, eq=False)
class Difference:
    """How two images differ: ``share`` of pixels, ``mask`` (H, W) of them, ``region``
    the pixel count of the largest 8-connected region and ``largest`` (H, W) its mask."""

    share: float
    mask: np.ndarray
    region: int
    largest: np.ndarray


def golden_name(time: float) -> str:
    """File name of the golden image of the frame at ``time`` seconds: t0005_000.png."""
    return f"t{time:08.3f}".replace(".", "_") + ".png"


def read_png(path: str | os.PathLike[str]) -> np.ndarray:
    import imageio.v3 as iio

    try:
        image = iio.imread(Path(path))
    except Exception as err:  # imageio raises many kinds for a bad file
        raise RenderError(f"{place(path)}: cannot read golden image ({err})") from err
    return np.asarray(image)[..., :3]


def diff_name(golden: Path) -> Path:
    """Where a mismatch against ``golden`` writes its diff image."""
    return golden.with_name(golden.stem + ".diff.png")


def write_png(path: str | os.PathLike[str], image: ArrayLike, *, overwrite: bool = True) -> None:
    """Write ``image`` (H, W, 3) uint8 as a PNG, atomically (:func:`replay.files.atomic_output`)."""
    import imageio.v3 as iio

    try:
        with atomic_output(path, suffix=".png", overwrite=overwrite) as tmp:
            iio.imwrite(tmp, np.asarray(image, dtype=np.uint8), extension=".png")
    except OSError as err:
        raise RenderError(f"{place(path)}: cannot write ({err.strerror or err})") from err


def region_limit(pixels: int, max_region: float = MAX_REGION) -> int:
    """The largest region, in pixels, an image of ``pixels`` pixels may differ in."""
    return max(MIN_REGION_PX, round(max_region * pixels))


def compare(
    image: ArrayLike, golden: ArrayLike, *, pixel_threshold: int = PIXEL_THRESHOLD
) -> Difference:
    """How ``image`` differs from ``golden`` (both (H, W, 3) uint8)."""
    image, golden = np.asarray(image), np.asarray(golden)
    if image.shape != golden.shape:
        raise RenderError(
            f"image is {image.shape[1]}x{image.shape[0]}, golden is "
            f"{golden.shape[1]}x{golden.shape[0]}"
        )
    differ = np.abs(image.astype(np.int16) - golden.astype(np.int16)).max(axis=-1)
    mask = differ > pixel_threshold
    from scipy import ndimage  # here: scipy costs the CLI's start-up

    labels, count = ndimage.label(mask, structure=_EIGHT)
    if count == 0:
        return Difference(0.0, mask, 0, np.zeros_like(mask))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    biggest = int(np.argmax(sizes))
    return Difference(float(mask.mean()), mask, int(sizes[biggest]), labels == biggest)


def check(
    image: np.ndarray,
    golden_path: Path,
    *,
    update: bool = False,
    pixel_threshold: int = PIXEL_THRESHOLD,
    tolerance: float = TOLERANCE,
    max_region: float = MAX_REGION,
) -> Verdict:
    """Compare ``image`` with the golden file (or (re)write it when ``update``)."""
    name = golden_path.name
    if update or not golden_path.exists():
        if not update:
            return Verdict(
                name, False, 1.0, f"{name}: no golden image (run with --update to create it)"
            )
        write_png(golden_path, image)
        return Verdict(name, True, 0.0, f"{name}: written")
    golden = read_png(golden_path)
    try:
        d = compare(image, golden, pixel_threshold=pixel_threshold)
    except RenderError as err:
        return Verdict(name, False, 1.0, f"{name}: {err}")
    limit = region_limit(d.mask.size, max_region)
    measures = f"{d.share:.4%} of pixels differ, largest region {d.region} px"
    diff = diff_name(golden_path)
    if d.share <= tolerance and d.region <= limit:
        diff.unlink(missing_ok=True)  # a diff left by an earlier mismatch is stale now
        return Verdict(name, True, d.share, f"{name}: ok ({measures})", region=d.region)
    overlay = (golden * 0.4).astype(np.uint8)
    overlay[d.mask] = (255, 0, 0)
    overlay[d.largest] = (255, 255, 0)
    write_png(diff, overlay)
    return Verdict(
        name,
        False,
        d.share,
        f"{name}: MISMATCH, {measures} (allowed {tolerance:.3%}, {limit} px); diff in {diff}",
        diff,
        d.region,
    )
