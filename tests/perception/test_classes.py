from __future__ import annotations

import numpy as np
import pytest

from perception import (
    CLASS_COLORS,
    CLASS_NAMES,
    NUM_CLASSES,
    InputError,
    class_id,
    colors_to_ids,
    ids_to_colors,
    read_colormap,
)


def test_shipped_copy_matches_shared(shared_data):
    names, colors = read_colormap(shared_data / "rugd" / "RUGD_annotation-colormap.txt")
    assert names == CLASS_NAMES
    np.testing.assert_array_equal(colors, CLASS_COLORS)


def test_ontology():
    assert NUM_CLASSES == 25
    assert CLASS_NAMES[0] == "void" and CLASS_NAMES[24] == "picnic-table"
    assert class_id("grass") == 3 and class_id("unknown") == -1
    with pytest.raises(InputError, match="lava"):
        class_id("lava")


def test_colour_round_trip():
    ids = np.arange(-1, NUM_CLASSES, dtype=np.int16).reshape(1, -1)
    rgb = ids_to_colors(ids)
    back = colors_to_ids(rgb)
    # -1 is drawn black, which is the colour of class 0 (void)
    np.testing.assert_array_equal(back[0, 1:], ids[0, 1:])
    assert back[0, 0] == 0
    odd = np.array([[[1, 2, 3]]], dtype=np.uint8)
    assert colors_to_ids(odd)[0, 0] == -1


def test_real_mask_uses_palette(shared_data):
    from PIL import Image

    mask = np.asarray(Image.open(shared_data / "rugd" / "annotations" / "trail-5_00001.png").convert("RGB"))
    ids = colors_to_ids(mask)
    assert ids.shape == mask.shape[:2]
    assert (ids >= 0).mean() > 0.99
