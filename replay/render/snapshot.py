"""Image regression: compare rendered frames with stored golden images.

A pixel differs when any channel differs by more than ``pixel_threshold`` (0-255); a
frame mismatches when more than ``tolerance`` of its pixels differ (a share, 0-1). The
defaults absorb anti-aliasing and backend noise at edges but catch an agent a body
width out of place. A mismatch writes a diff image: the golden frame dimmed, with the
differing pixels in red.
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


@dataclass(frozen=True)
class Verdict:
    name: str
    ok: bool
    share: float  # of pixels that differ
    message: str
    diff: Path | None = None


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


def compare(
    image: ArrayLike,
    golden: ArrayLike,
    *,
    pixel_threshold: int = PIXEL_THRESHOLD,
    tolerance: float = TOLERANCE,
) -> tuple[float, np.ndarray]:
    """Share of differing pixels and the (H, W) mask of them."""
    image, golden = np.asarray(image), np.asarray(golden)
    if image.shape != golden.shape:
        raise RenderError(
            f"image is {image.shape[1]}x{image.shape[0]}, golden is "
            f"{golden.shape[1]}x{golden.shape[0]}"
        )
    differ = np.abs(image.astype(np.int16) - golden.astype(np.int16)).max(axis=-1)
    mask = differ > pixel_threshold
    return float(mask.mean()), mask


def check(
    image: np.ndarray,
    golden_path: Path,
    *,
    update: bool = False,
    pixel_threshold: int = PIXEL_THRESHOLD,
    tolerance: float = TOLERANCE,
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
        share, mask = compare(image, golden, pixel_threshold=pixel_threshold)
    except RenderError as err:
        return Verdict(name, False, 1.0, f"{name}: {err}")
    diff = diff_name(golden_path)
    if share <= tolerance:
        diff.unlink(missing_ok=True)  # a diff left by an earlier mismatch is stale now
        return Verdict(name, True, share, f"{name}: ok ({share:.4%} of pixels differ)")
    overlay = (golden * 0.4).astype(np.uint8)
    overlay[mask] = (255, 0, 0)
    write_png(diff, overlay)
    return Verdict(
        name,
        False,
        share,
        f"{name}: MISMATCH, {share:.3%} of pixels differ "
        f"(tolerance {tolerance:.3%}); diff in {diff}",
        diff,
    )
