"""Inference with onnxruntime: the shipped model, tiny models built here, wrong models, the CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper
from PIL import Image

from perception import (
    CLASS_NAMES,
    NUM_CLASSES,
    InputError,
    ModelError,
    ModelInfo,
    Segmenter,
    colors_to_ids,
    segment_file,
    shipped_model_path,
)
from perception._segmentation import upsampled_argmax
from perception.training._metrics import confusion_matrix, scores_from_confusion
from scenarios.cli import main

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
IMAGE = FIXTURES / "rugd_trail-9_00001_172x138.jpg"
MASK = FIXTURES / "rugd_trail-9_00001_172x138_mask.png"
RED, BLUE = CLASS_NAMES.index("asphalt"), CLASS_NAMES.index("water")


def _info(**kw) -> ModelInfo:
    base = dict(class_names=CLASS_NAMES, input_hw=(16, 20), mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0))
    return ModelInfo(**{**base, **kw})


def _tiny(path: Path, *, classes=NUM_CLASSES, shape=("N", 3, 16, 20), metadata=None, rank3=False) -> Path:
    """A 1x1-convolution 'segmenter': red pixels -> asphalt, blue -> water, the rest far below."""
    if rank3:
        x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["C", "H", "W"])
        y = helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["C", "H", "W"])
        graph = helper.make_graph([helper.make_node("Relu", ["image"], ["logits"])], "g", [x], [y])
    else:
        w = np.zeros((classes, 3, 1, 1), np.float32)
        b = np.full(classes, -5.0, np.float32)
        w[RED % classes, 0] = 10.0
        w[BLUE % classes, 2] = 10.0
        x = helper.make_tensor_value_info("image", TensorProto.FLOAT, list(shape))
        y = helper.make_tensor_value_info(
            "logits", TensorProto.FLOAT, [shape[0], classes, shape[2], shape[3]]
        )
        inits = [numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")]
        graph = helper.make_graph(
            [helper.make_node("Conv", ["image", "w", "b"], ["logits"])], "g", [x], [y], inits
        )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, _info().to_metadata() if metadata is None else metadata)
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return path


def _red_blue(h=30, w=40):
    img = np.zeros((h, w, 3), np.uint8)
    img[:, : w // 2, 0] = 255
    img[:, w // 2 :, 2] = 255
    return img


# ---- tiny models: the pipeline itself ----------------------------------------------------------


@pytest.mark.parametrize("size", [(30, 40), (16, 20), (7, 9), (101, 57)])
def test_predict_resizes_back_to_each_image(tmp_path, size):
    seg = Segmenter(_tiny(tmp_path / "m.onnx"))
    h, w = size
    out = seg.predict(_red_blue(h, w), confidence=True)[0]
    assert out.class_id.shape == (h, w) and out.class_id.dtype == np.int16
    assert np.all(out.class_id[:, : w // 2 - 1] == RED)
    assert np.all(out.class_id[:, w // 2 + 1 :] == BLUE)
    assert out.confidence.shape == (h, w) and out.confidence.dtype == np.float32
    assert np.all((out.confidence > 0) & (out.confidence <= 1))
    assert out.confidence[0, 0] > 0.99  # logit 5 against 24 logits of -5


def test_batches_give_the_same_as_single_images(tmp_path):
    seg = Segmenter(_tiny(tmp_path / "m.onnx"), batch_size=2)
    rng = np.random.default_rng(0)
    imgs = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for h, w in [(30, 40), (12, 50), (64, 64)]]
    batch = seg.predict(imgs)
    for im, b in zip(imgs, batch, strict=True):
        np.testing.assert_array_equal(seg.predict(im)[0].class_id, b.class_id)


def test_colour_order_from_metadata(tmp_path):
    bgr = _tiny(tmp_path / "bgr.onnx", metadata=_info(color_order="BGR").to_metadata())
    out = Segmenter(bgr).predict(_red_blue())[0]
    assert out.class_id[0, 0] == BLUE and out.class_id[0, -1] == RED


def test_fixed_batch_model(tmp_path):
    seg = Segmenter(_tiny(tmp_path / "m.onnx", shape=(1, 3, 16, 20)), batch_size=8)
    assert seg.batch_size == 1
    assert len(seg.predict([_red_blue(), _red_blue(20, 20)])) == 2


def test_pixels_below_the_calibrated_confidence_get_no_class(tmp_path):
    """Grey pixels give every class the same logit: confidence 1/25, below any threshold; red stays."""
    img = _red_blue(30, 40)
    img[10:20] = 0
    plain = Segmenter(_tiny(tmp_path / "a.onnx")).predict(img, confidence=True)[0]
    meta = _info(temperature=2.0, min_confidence=0.5).to_metadata()
    seg = Segmenter(_tiny(tmp_path / "b.onnx", metadata=meta))
    assert seg.info.temperature == 2.0 and seg.info.min_confidence == 0.5
    out = seg.predict(img, confidence=True)[0]
    assert np.all(out.class_id[10:20] == -1) and np.all(out.class_id[:8, :18] == RED)
    assert np.all(out.class_id[:8, 22:] == BLUE)
    # the temperature softens the confidence (logit 5 against -5: 0.998 at T = 1, 0.86 at T = 2)
    assert out.confidence[0, 0] == pytest.approx(1 / (1 + 24 * np.exp(-5)), rel=1e-4)
    assert plain.confidence[0, 0] == pytest.approx(1 / (1 + 24 * np.exp(-10)), rel=1e-4)
    np.testing.assert_allclose(out.confidence[12, 5], 1 / 25, rtol=1e-4)
    # abstain=False: every pixel its arg-max class, as the IoU scores want
    assert seg.predict(img, abstain=False)[0].class_id.min() >= 0
    np.testing.assert_array_equal(seg.predict(img, abstain=False)[0].class_id, plain.class_id)


def test_upsampled_argmax_is_exact_bilinear():
    rng = np.random.default_rng(2)
    lg = cv2.GaussianBlur(rng.standard_normal((32, 40, 25)).astype(np.float32), (0, 0), 3).transpose(2, 0, 1)
    for size in [(69, 86), (32, 40), (20, 25), (100, 41)]:
        ref = np.stack(
            [cv2.resize(p, (size[1], size[0]), interpolation=cv2.INTER_LINEAR) for p in lg]
        ).argmax(0)
        np.testing.assert_array_equal(upsampled_argmax(np.ascontiguousarray(lg), size), ref)


# ---- wrong models: clear errors ---------------------------------------------------------------


def test_wrong_class_count(tmp_path):
    with pytest.raises(ModelError, match="10 classes, expected 25"):
        Segmenter(_tiny(tmp_path / "m.onnx", classes=10))


def test_wrong_rank(tmp_path):
    with pytest.raises(ModelError, match="rank 4"):
        Segmenter(_tiny(tmp_path / "m.onnx", rank3=True))


def test_input_size_must_match_metadata(tmp_path):
    with pytest.raises(ModelError, match="metadata says 16 x 20"):
        Segmenter(_tiny(tmp_path / "m.onnx", shape=("N", 3, 32, 32)))
    with pytest.raises(ModelError, match="3 colour channels"):
        Segmenter(_tiny(tmp_path / "m.onnx", shape=("N", 4, 16, 20)))


def test_metadata_problems(tmp_path):
    with pytest.raises(ModelError, match=r"metadata lacks .*class_names"):
        Segmenter(_tiny(tmp_path / "a.onnx", metadata={"format": "trav-stack-segmentation/1"}))
    bad_names = _info().to_metadata() | {"class_names": '["grass", "tree"]'}
    with pytest.raises(ModelError, match="2 names"):
        Segmenter(_tiny(tmp_path / "b.onnx", metadata=bad_names))
    with pytest.raises(ModelError, match="'mean' must be 3 numbers"):
        Segmenter(_tiny(tmp_path / "c.onnx", metadata=_info().to_metadata() | {"mean": "[0.5]"}))
    with pytest.raises(ModelError, match="color_order"):
        Segmenter(_tiny(tmp_path / "d.onnx", metadata=_info().to_metadata() | {"color_order": "HSV"}))
    with pytest.raises(ModelError, match="'temperature' must be a number > 0"):
        Segmenter(_tiny(tmp_path / "e.onnx", metadata=_info().to_metadata() | {"temperature": "-1"}))
    with pytest.raises(ModelError, match=r"'min_confidence' must be a number in \[0, 1\]"):
        Segmenter(_tiny(tmp_path / "f.onnx", metadata=_info().to_metadata() | {"min_confidence": "x"}))


def test_not_a_model_and_missing_file(tmp_path):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not an onnx file")
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        Segmenter(junk)
    with pytest.raises(InputError, match="not found"):
        Segmenter(tmp_path / "missing.onnx")


def test_bad_images(tmp_path):
    seg = Segmenter(_tiny(tmp_path / "m.onnx"))
    with pytest.raises(InputError, match=r"images\[0\] must be \(H, W, 3\) uint8"):
        seg.predict(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(InputError, match="empty"):
        seg.predict([])


def test_metadata_round_trip():
    info = _info(version="9.test", training={"epochs": 3}, temperature=1.37, min_confidence=0.62)
    back = ModelInfo.from_metadata(info.to_metadata())
    assert back.input_hw == (16, 20) and back.version == "9.test" and dict(back.training) == {"epochs": 3}
    assert (back.temperature, back.min_confidence) == (1.37, 0.62)
    old = {k: v for k, v in info.to_metadata().items() if k not in ("temperature", "min_confidence")}
    assert (ModelInfo.from_metadata(old).temperature, ModelInfo.from_metadata(old).min_confidence) == (
        1.0,
        0.0,
    )


# ---- the shipped model ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shipped():
    return Segmenter()


def test_shipped_model_loads_and_fits_the_package(shipped):
    path = shipped_model_path()
    assert path.is_file() and path.stat().st_size <= 10e6
    assert shipped.info.class_names == CLASS_NAMES
    h, w = shipped.info.input_hw
    assert h % 32 == 0 and w % 32 == 0
    training = shipped.info.training
    assert "rugd_validation" in training["data"] and len(training["data"]["ycor_test"]) == 100
    # calibrated: the metadata's temperature and threshold are the ones fitted and recorded
    assert shipped.info.temperature == pytest.approx(training["calibration"]["temperature"], abs=1e-4)
    assert (
        0 < shipped.info.min_confidence == pytest.approx(training["calibration"]["min_confidence"], abs=1e-4)
    )


def test_shipped_model_on_the_fixture(shipped):
    rgb = np.asarray(Image.open(IMAGE).convert("RGB"))
    truth = colors_to_ids(np.asarray(Image.open(MASK).convert("RGB")))
    out = shipped.predict(rgb, confidence=True)[0]
    assert out.class_id.shape == rgb.shape[:2]
    assert out.class_id.min() >= -1 and out.class_id.max() < NUM_CLASSES
    assert np.all((out.confidence > 0) & (out.confidence <= 1))
    unsure = out.confidence < shipped.info.min_confidence
    np.testing.assert_array_equal(out.class_id < 0, unsure)
    # trail-9 (a gravel trail between grass and trees) is a training frame now; the scores of
    # held-out frames are bench/segmentation.py's. Most pixels right, sky, tree and grass found.
    full = shipped.predict(rgb, abstain=False)[0].class_id
    np.testing.assert_array_equal(full[~unsure], out.class_id[~unsure])
    scores = scores_from_confusion(confusion_matrix(full, truth))
    assert scores.pixel_accuracy > 0.7
    assert min(scores.per_class()[c] for c in ("sky", "tree", "grass")) > 0.5


def test_segment_file_and_cli(tmp_path, shipped):
    mask_path, over_path = segment_file(IMAGE, tmp_path / "out" / "m.png", model=shipped)
    ids = colors_to_ids(np.asarray(Image.open(mask_path).convert("RGB")))
    rgb = np.asarray(Image.open(IMAGE).convert("RGB"))
    expected = shipped.predict(rgb)[0].class_id
    np.testing.assert_array_equal(ids, np.where(expected < 0, 0, expected))  # no class is black, as void
    assert over_path.name == "m_overlay.png" and np.asarray(Image.open(over_path)).shape == rgb.shape
    assert main(["segment", str(IMAGE), "-o", str(tmp_path / "cli.png")]) == 0
    assert (tmp_path / "cli_overlay.png").is_file()
    with pytest.raises(InputError, match=r"\.png"):
        segment_file(IMAGE, tmp_path / "m.jpg", model=shipped)


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["segment", str(tmp_path / "none.png"), "-o", str(tmp_path / "m.png")]) == 2
    assert "none.png does not exist" in capsys.readouterr().err
    bad = _tiny(tmp_path / "bad.onnx", classes=7)
    assert main(["segment", str(IMAGE), "--model", str(bad), "-o", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "7 classes" in err


# ---- scores -----------------------------------------------------------------------------------


def test_iou_by_hand():
    truth = np.array([[0, 0, 1, 1], [2, 2, -1, -1]])
    pred = np.array([[0, 1, 1, 1], [2, 0, 5, 5]])
    s = scores_from_confusion(confusion_matrix(pred, truth))
    # class 0: TP 1, FP 1, FN 1 -> 1/3; class 1: TP 2, FP 1 -> 2/3; class 2: TP 1, FN 1 -> 1/2
    np.testing.assert_allclose([s.iou[0], s.iou[1], s.iou[2]], [1 / 3, 2 / 3, 1 / 2])
    assert np.isnan(s.iou[5])  # predicted only on ignored pixels, absent from the truth
    assert s.miou == pytest.approx((1 / 3 + 2 / 3 + 1 / 2) / 3)
    assert s.pixel_accuracy == pytest.approx(4 / 6)


def test_camera_labels_into_the_analyser(tmp_path):
    """Image -> Segmenter -> projection -> votes -> analyser: water (g = 1) makes T = 0 where it is seen."""
    from perception import CameraModel, TraversabilityAnalyser, apply_camera_labels

    xy = np.stack(np.meshgrid(np.arange(0, 3, 0.05), np.arange(0, 3, 0.05)), -1).reshape(-1, 2)
    ana = TraversabilityAnalyser("rover")
    ana.update(np.c_[xy, np.zeros(len(xy))])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down from 3 m, u along world x
    T[:3, 3] = -T[:3, :3] @ np.array([1.5, 1.5, 3.0])
    cam = CameraModel(64, 64, [[50.0, 0, 31.5], [0, 50.0, 31.5], [0, 0, 1]], T_cam_from_ref=T)
    changed = apply_camera_labels(
        ana, [_red_blue(64, 64)], [cam], segmenter=Segmenter(_tiny(tmp_path / "m.onnx"))
    )
    cloud = ana.cloud
    x = cloud.xyz[:, 0]
    asphalt, water = cloud.surface & (x < 1.3), cloud.surface & (x > 1.7)
    assert np.all(cloud.class_id[asphalt] == RED) and np.all(cloud.class_id[water] == BLUE)
    np.testing.assert_allclose(cloud.traversability[asphalt], 1.0)
    np.testing.assert_allclose(cloud.traversability[water], 0.0)
    assert len(changed) == int((cloud.class_id >= 0).sum())


def test_class_offsets_move_the_logits_and_the_decisions(tmp_path):
    """The metadata's class offsets are added to every logit: +11 on grass beats asphalt's 5 on red."""
    img = _red_blue(30, 40)
    plain = Segmenter(_tiny(tmp_path / "a.onnx"))
    offsets = np.zeros(NUM_CLASSES)
    grass = CLASS_NAMES.index("grass")
    offsets[grass] = 11.0
    seg = Segmenter(_tiny(tmp_path / "b.onnx", metadata=_info(class_offsets=tuple(offsets)).to_metadata()))
    assert seg.info.class_offsets == tuple(offsets)
    np.testing.assert_allclose(
        seg.logits(img), plain.logits(img) + offsets[None, :, None, None].astype(np.float32), atol=1e-5
    )
    out = seg.predict(img)[0].class_id
    assert np.all(out[:, :18] == grass) and np.all(out[:, 22:] == grass)  # 6 > 5 on blue as on red


def test_class_offsets_round_trip_and_bad_ones_name_the_key(tmp_path):
    offs = tuple(float(v) for v in np.linspace(-1, 1, NUM_CLASSES))
    back = ModelInfo.from_metadata(_info(class_offsets=offs).to_metadata())
    assert back.class_offsets == offs
    assert "class_offsets" not in _info().to_metadata()  # none: the key is left out
    assert ModelInfo.from_metadata(_info().to_metadata()).class_offsets == ()
    for bad in ("[1, 2]", '["a"]' + "", "[NaN]", "{}"):
        with pytest.raises(ModelError, match="'class_offsets' must be 25 finite numbers"):
            ModelInfo.from_metadata(_info().to_metadata() | {"class_offsets": bad})
    with pytest.raises(ModelError, match="'class_offsets' is not JSON"):
        ModelInfo.from_metadata(_info().to_metadata() | {"class_offsets": "[1,"})


def test_a_one_pixel_image_is_named(tmp_path, capsys):
    cv2 = pytest.importorskip("cv2")
    cv2.imwrite(str(tmp_path / "dot.png"), np.zeros((1, 1, 3), np.uint8))
    assert main(["segment", str(tmp_path / "dot.png"), "-o", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert "dot.png: 1 x 1 pixels is too small to segment" in err and "\n" not in err
