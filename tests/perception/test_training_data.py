"""Training data without torch: targets across label sets, coarse scores, splits, YCOR, calibration."""

from __future__ import annotations

import numpy as np
import pytest

from perception import CLASS_NAMES, InputError
from perception.training import (
    COARSE_NAMES,
    NUM_TARGETS,
    RUGD_VALIDATION_FRAMES,
    TARGET_NAMES,
    YCOR_CLASSES,
    Sample,
    calibrate,
    coarse_confusion,
    coarse_of_prediction,
    coarse_of_target,
    group_matrix,
    read_ycor,
    rugd_holdout,
    scores_from_confusion,
    ycor_names,
    ycor_split,
)
from perception.training._targets import ycor_lut

C = CLASS_NAMES.index


def test_groups_cover_what_their_labels_mean():
    g = group_matrix()
    assert g.shape == (NUM_TARGETS, 25) and np.all(g[:25] == np.eye(25, dtype=bool))
    veg = g[TARGET_NAMES.index("vegetation")]
    assert set(np.flatnonzero(veg)) == {C("tree"), C("bush")}
    trail = g[TARGET_NAMES.index("trail ground")]
    assert trail[C("dirt")] and trail[C("gravel")] and trail[C("asphalt")] and not trail[C("grass")]
    obstacle = g[TARGET_NAMES.index("obstacle")]
    assert obstacle[C("rock")] and obstacle[C("container/generic-object")] and not obstacle[C("bush")]
    # every RUGD class but void is in exactly one coarse class; void in none
    coarse = coarse_of_prediction(np.arange(25))
    assert coarse[C("void")] == -1 and np.all(coarse[1:] >= 0)


def test_ycor_ids_map_onto_targets():
    lut = ycor_lut()
    name = {i: TARGET_NAMES[lut[i]] if lut[i] >= 0 else None for i in range(len(YCOR_CLASSES))}
    assert name == {
        0: None,
        1: "sky",
        2: "trail ground",
        3: "trail ground",
        4: "grass",
        5: "vegetation",
        6: "bush",
        7: "water",
        8: "obstacle",
    }
    assert np.all(lut[9:] == -1)
    coarse = coarse_of_target(lut[: len(YCOR_CLASSES)])
    assert [COARSE_NAMES[c] if c >= 0 else None for c in coarse] == [
        None,
        "sky",
        "trail ground",
        "trail ground",
        "grass",
        "vegetation",
        "vegetation",
        "water",
        "obstacle",
    ]


def test_coarse_confusion_counts_void_as_a_miss():
    target = np.array([[TARGET_NAMES.index("vegetation"), C("grass"), C("void"), -1]])
    pred = np.array([[C("bush"), C("void"), C("grass"), C("sky")]])
    cm = coarse_confusion(pred, target)
    s = scores_from_confusion(cm)
    assert s.names[-1] == "none" and cm.sum() == 2  # void truth and -1 ignored
    assert s.per_class() == {"grass": 0.0, "vegetation": 1.0}


def test_rugd_holdout_rule():
    names = [
        "creek_00001",
        "park-1_00001",
        "park-1_02001",
        "park-2_00501",
        "park-8_00001",
        "trail-10_00001",
        "trail-11_00001",
        "trail-12_00501",
        "trail-13_00001",
        "trail-14_01001",
        "trail-15_00001",
        "trail-3_00001",
        "trail-3_02001",
        "trail-4_00001",
        "trail-5_00001",
        "trail-6_00001",
        "trail-7_00001",
        "trail-9_00001",
        "trail_00001",
        "trail_02001",
    ]
    assert tuple(rugd_holdout(names)) == RUGD_VALIDATION_FRAMES
    # a held-out frame takes its whole sequence along: no sequence is in both sets
    held = rugd_holdout(names, step=6)
    assert {"trail-3_00001", "trail-3_02001", "trail_00001", "trail_02001"} <= set(held)
    assert rugd_holdout(list(reversed(names))) == rugd_holdout(names)


def test_ycor_split_is_in_whole_stretches_with_gaps():
    names = [f"{i:04d}" for i in range(831)]
    s = ycor_split(names)
    assert (len(s.test), len(s.calibration), len(s.dropped), len(s.train)) == (100, 50, 57, 624)
    sets = [set(s.train), set(s.calibration), set(s.test), set(s.dropped)]
    assert sum(map(len, sets)) == 831 and len(set.union(*sets)) == 831
    idx = {n: i for i, n in enumerate(names)}
    test = np.array(sorted(idx[n] for n in s.test))
    assert np.count_nonzero(np.diff(test) != 1) == 4  # five stretches of 20
    train = np.array(sorted(idx[n] for n in s.train))
    held = np.array(sorted(idx[n] for n in (*s.test, *s.calibration)))
    assert np.abs(train[:, None] - held[None]).min() > 3  # no training frame within 3 of a held-out one
    with pytest.raises(InputError, match="cannot split"):
        ycor_split(names[:50])


def test_ycor_folder(shared_data, tmp_path):
    names = ycor_names(shared_data / "ycor")
    assert len(names) == 831
    (a,) = read_ycor(shared_data / "ycor", names[:1])
    assert a.source == "ycor" and a.rgb.shape == (272, 512, 3) and a.label.shape == (272, 512)
    assert a.label.min() >= -1 and a.label.max() < NUM_TARGETS and np.any(a.label == -1)  # the hood is void
    (tmp_path / "images").mkdir()
    with pytest.raises(InputError, match="no labels/ subfolder"):
        ycor_names(tmp_path)
    with pytest.raises(InputError, match="not found"):
        read_ycor(shared_data / "ycor", ["nope"])


class _FixedLogits:
    """A stand-in segmenter whose logits are given (image i has value i): what ``calibrate`` reads."""

    def __init__(self, logits):
        self._logits = logits

    def logits(self, images):
        return self._logits[[int(im[0, 0, 0]) for im in images]]


def test_calibration_recovers_the_temperature_and_meets_the_accuracy():
    rng = np.random.default_rng(0)
    n, h, w = 8, 12, 16
    target = rng.integers(0, 25, (n, h, w))
    # logits of a model that is right with probability softmax(true scale) but 3x over-confident
    base = rng.normal(0, 1, (n, 25, h, w))
    base += 2.0 * (np.arange(25)[None, :, None, None] == target[:, None])
    draws = np.exp(base) / np.exp(base).sum(1, keepdims=True)
    labels = np.array(
        [[[rng.choice(25, p=draws[i, :, y, x]) for x in range(w)] for y in range(h)] for i in range(n)]
    )
    samples = [Sample(f"s{i}", np.full((h, w, 3), i, np.uint8), labels[i].astype(np.int16)) for i in range(n)]
    cal = calibrate(_FixedLogits(3.0 * base.astype(np.float32)), samples, target_accuracy=0.6)
    assert cal.temperature == pytest.approx(3.0, rel=0.2)
    assert cal.nll_after < cal.nll_before
    assert cal.kept_accuracy >= 0.6 and 0 < cal.coverage < 1 and cal.min_confidence > 0
    with pytest.raises(InputError, match="target_accuracy"):
        calibrate(_FixedLogits(base), samples, target_accuracy=1.0)
