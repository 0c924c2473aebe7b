"""Training data: the RUGD and YCOR folder layouts and arrays of simulator renders (numpy only).

RUGD layout: ``DIR/images/NAME.png`` (RGB) and ``DIR/annotations/NAME.png`` (colour mask in RUGD's
palette, see :mod:`perception._classes`) with the same file names. YCOR layout: ``DIR/images/NNNN.jpg``
and ``DIR/labels/NNNN.png`` (palette PNG whose values are YCOR's class ids, mapped onto training
targets by :data:`perception.training.YCOR_TARGETS`). A sample is one frame as plain arrays; its
label holds target ids (:mod:`._targets`: a RUGD class, or a group of them), ``-1`` where ignored
(colours outside the palette, YCOR's void).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._classes import UNKNOWN_CLASS, colors_to_ids
from .._errors import InputError
from .._segmentation import read_image
from ._targets import NUM_TARGETS, ycor_lut

__all__ = [
    "IMAGE_SUFFIXES",
    "RUGD_VALIDATION_FRAMES",
    "Sample",
    "read_rugd",
    "read_ycor",
    "rugd_names",
    "samples_from_arrays",
    "split_rugd",
    "ycor_names",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")

#: RUGD frames of ``../shared/data/rugd`` held out for validation, by the rule of
#: :func:`perception.training.rugd_holdout` (every fifth sorted name from the first, with its
#: sequence): a creek, two grassy gravel trails and a forest trail. The other 16 train.
RUGD_VALIDATION_FRAMES = ("creek_00001", "trail-10_00001", "trail-15_00001", "trail-6_00001")


@dataclass(frozen=True)
class Sample:
    """One labelled frame.

    Attributes
    ----------
    name : str
        Frame name (file stem, or ``sim_00012`` for a render).
    rgb : (H, W, 3) uint8 ndarray
        Image, RGB order.
    label : (H, W) int16 ndarray
        Target id per pixel (a RUGD class 0-24, or a group of them 25-27, see
        :data:`perception.training.TARGET_NAMES`), ``UNKNOWN_CLASS`` (-1) where unlabelled.
    source : str
        ``"rugd"``, ``"ycor"`` or ``"sim"``.
    """

    name: str
    rgb: np.ndarray
    label: np.ndarray
    source: str = "rugd"

    def __post_init__(self) -> None:
        rgb, label = np.asarray(self.rgb), np.asarray(self.label)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(
                f"sample {self.name!r}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}"
            )
        if label.shape != rgb.shape[:2]:
            raise InputError(
                f"sample {self.name!r}: label shape {label.shape} does not match the image {rgb.shape[:2]}"
            )
        if not np.issubdtype(label.dtype, np.integer):
            raise InputError(f"sample {self.name!r}: label must be integer class ids, got {label.dtype}")
        label = label.astype(np.int16, copy=False)
        bad = (label < UNKNOWN_CLASS) | (label >= NUM_TARGETS)
        if np.any(bad):
            raise InputError(
                f"sample {self.name!r}: class ids must be -1..{NUM_TARGETS - 1}, got {int(label[bad][0])}"
            )
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "label", label)


def rugd_names(folder: str | Path) -> list[str]:
    """Frame names (file stems) of a RUGD-layout folder that have both an image and an annotation."""
    root = Path(folder)
    img_dir, ann_dir = root / "images", root / "annotations"
    for d in (img_dir, ann_dir):
        if not d.is_dir():
            raise InputError(
                f"RUGD folder {root} has no {d.name}/ subfolder (expected images/ and annotations/)"
            )
    images = {p.stem: p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    masks = {p.stem for p in ann_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    names = sorted(set(images) & masks)
    if not names:
        raise InputError(f"RUGD folder {root}: no image in images/ has an annotation of the same name")
    return names


def read_rugd(folder: str | Path, names: Iterable[str] | None = None) -> list[Sample]:
    """Read frames of a RUGD-layout folder.

    Parameters
    ----------
    folder : str or Path
        Folder with ``images/`` and ``annotations/``.
    names : iterable of str, optional
        Frame names to read (default: every frame with both files).

    Returns
    -------
    list of Sample
        In the order of ``names`` (sorted by default).
    """
    root = Path(folder)
    available = rugd_names(root)
    wanted = available if names is None else list(names)
    missing = sorted(set(wanted) - set(available))
    if missing:
        raise InputError(f"RUGD folder {root}: frames not found (image and annotation): {', '.join(missing)}")
    out = []
    for name in wanted:
        img = _find(root / "images", name)
        ann = _find(root / "annotations", name)
        rgb, mask = read_image(img), read_image(ann)
        if mask.shape != rgb.shape:
            raise InputError(f"{ann}: mask size {mask.shape[:2]} differs from the image's {rgb.shape[:2]}")
        out.append(Sample(name, rgb, colors_to_ids(mask), "rugd"))
    return out


def ycor_names(folder: str | Path) -> list[str]:
    """Frame names (file stems) of a YCOR-layout folder that have both an image and a label PNG, sorted."""
    root = Path(folder)
    img_dir, lab_dir = root / "images", root / "labels"
    for d in (img_dir, lab_dir):
        if not d.is_dir():
            raise InputError(f"YCOR folder {root} has no {d.name}/ subfolder (expected images/ and labels/)")
    images = {p.stem for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    labels = {p.stem for p in lab_dir.iterdir() if p.suffix.lower() == ".png"}
    names = sorted(images & labels)
    if not names:
        raise InputError(f"YCOR folder {root}: no image in images/ has a label PNG of the same name")
    return names


def read_ycor(folder: str | Path, names: Iterable[str] | None = None) -> list[Sample]:
    """Read frames of a YCOR-layout folder, labels as training targets.

    Parameters
    ----------
    folder : str or Path
        Folder with ``images/`` (JPEG or PNG) and ``labels/`` (palette PNGs of YCOR class ids).
    names : iterable of str, optional
        Frame names to read (default: every frame with both files, sorted).

    Returns
    -------
    list of Sample
        ``source == "ycor"``; label values mapped by :data:`perception.training.YCOR_TARGETS`
        (void and values above 8 ignored).
    """
    from PIL import Image

    root = Path(folder)
    available = ycor_names(root)
    wanted = available if names is None else list(names)
    missing = sorted(set(wanted) - set(available))
    if missing:
        raise InputError(f"YCOR folder {root}: frames not found (image and label): {', '.join(missing)}")
    lut = ycor_lut()
    out = []
    for name in wanted:
        path = root / "labels" / f"{name}.png"
        try:
            with Image.open(path) as im:
                if im.mode not in ("P", "L"):
                    raise InputError(
                        f"{path}: a YCOR label must be a palette or grey PNG, got mode {im.mode}"
                    )
                values = np.asarray(im)
        except OSError as exc:
            raise InputError(f"cannot read label {path}: {exc}") from None
        rgb = read_image(_find(root / "images", name))
        if values.shape != rgb.shape[:2]:
            raise InputError(f"{path}: label size {values.shape} differs from the image's {rgb.shape[:2]}")
        out.append(Sample(name, rgb, lut[values], "ycor"))
    return out


def _find(folder: Path, stem: str) -> Path:
    for suffix in IMAGE_SUFFIXES:
        for s in (suffix, suffix.upper()):
            if (folder / f"{stem}{s}").is_file():
                return folder / f"{stem}{s}"
    raise InputError(f"no image named {stem} in {folder}")


def split_rugd(
    samples: Sequence[Sample], validation: Iterable[str] = RUGD_VALIDATION_FRAMES
) -> tuple[list[Sample], list[Sample]]:
    """Split samples into (train, validation) by frame name; validation names absent are ignored."""
    val = set(validation)
    return [s for s in samples if s.name not in val], [s for s in samples if s.name in val]


def samples_from_arrays(
    pairs: Iterable[tuple[np.ndarray, np.ndarray]], *, source: str = "sim", prefix: str = "sim"
) -> list[Sample]:
    """Wrap (rgb (H, W, 3) uint8, mask (H, W) int class ids) pairs, e.g. simulator renders, as samples."""
    return [Sample(f"{prefix}_{i:05d}", rgb, mask, source) for i, (rgb, mask) in enumerate(pairs)]
