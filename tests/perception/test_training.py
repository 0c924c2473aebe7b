"""Training the UNet (torch, the optional extra): model, augmentation, loop, export, datasets."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from perception import CLASS_COLORS, CLASS_NAMES, ConfigError, InputError, ModelInfo, Segmenter  # noqa: E402
from perception.training import (  # noqa: E402
    RUGD_VALIDATION_FRAMES,
    AugmentParams,
    Sample,
    TrainConfig,
    UNet,
    UNetConfig,
    augment,
    evaluate_segmenter,
    export_onnx,
    read_rugd,
    samples_from_arrays,
    split_rugd,
    train_segmentation_model,
    train_unet,
)

TINY_UNET = UNetConfig(base_channels=4, max_channels=8, depth=2, stem_stride=2)


def _tiny_config(**kw) -> TrainConfig:
    base = dict(
        input_hw=(32, 40),
        crop_hw=(24, 32),
        unet=TINY_UNET,
        epochs=2,
        steps_per_epoch=2,
        batch_size=2,
        threads=1,
    )
    return TrainConfig(**{**base, **kw})


def _colour_samples(n=4, seed=0, h=30, w=36):
    """Frames whose pixels are painted in their class's RUGD colour: a learnable toy task."""
    rng = np.random.default_rng(seed)
    classes = np.array([CLASS_NAMES.index(c) for c in ("grass", "sky", "asphalt")])
    out = []
    for _ in range(n):
        lab = np.empty((h, w), np.int16)
        split = rng.integers(h // 3, 2 * h // 3)
        lab[:split] = classes[1]
        lab[split:] = classes[0]
        lab[split:, rng.integers(0, w // 2) :][:, : w // 3] = classes[2]
        out.append((CLASS_COLORS[lab].astype(np.uint8), lab))
    return samples_from_arrays(out)


@pytest.mark.parametrize("stem", [1, 2])
def test_unet_shapes(stem):
    net = UNet(UNetConfig(base_channels=4, max_channels=16, depth=3, stem_stride=stem)).eval()
    with torch.inference_mode():
        y = net(torch.zeros(2, 3, 48, 64))
    assert y.shape == (2, 25, 48 // stem, 64 // stem)
    assert net.num_parameters() > 0


def test_default_unet_is_small_enough():
    net = UNet(TrainConfig().unet)
    assert net.num_parameters() * 4 < 10e6  # float32 weights fit the 10 MB budget


def test_configs_name_the_bad_field():
    with pytest.raises(ConfigError, match="stem_stride"):
        UNetConfig(stem_stride=3).validate()
    with pytest.raises(ConfigError, match="crop_hw"):
        _tiny_config(crop_hw=(25, 32)).validate()
    with pytest.raises(ConfigError, match="scale_range"):
        AugmentParams(scale_range=(2.0, 1.0)).validate()
    with pytest.raises(ConfigError, match="batch_size"):
        _tiny_config(batch_size=1).validate()


def test_augment_keeps_image_and_labels_aligned():
    (s,) = _colour_samples(1, h=60, w=72)
    rng = np.random.default_rng(1)
    still = AugmentParams(brightness=0, contrast=0, saturation=0, hue_deg=0, white_balance=0, flip_prob=0.5)
    for _ in range(10):
        img, lab = augment(s.rgb, s.label, rng, input_hw=(32, 40), crop_hw=(24, 32), params=still)
        assert img.shape == (24, 32, 3) and lab.shape == (24, 32) and lab.dtype == np.int16
        # away from class borders the colour of each pixel is its label's colour
        interior = np.ones_like(lab, bool)
        for axis in (0, 1):
            d = np.diff(lab, axis=axis) != 0
            pad = [(0, 0), (0, 0)]
            pad[axis] = (1, 0)
            interior &= ~np.pad(d, pad) & ~np.pad(d, [(p[1], p[0]) for p in pad])
        interior &= lab >= 0
        interior[[0, -1]] = interior[:, [0, -1]] = False  # bilinear blends the frame's black border in
        assert interior.sum() > 100
        np.testing.assert_allclose(img[interior], CLASS_COLORS[lab[interior]], atol=10)  # HSV round trip


def test_augment_is_seeded():
    (s,) = _colour_samples(1)
    a = augment(s.rgb, s.label, np.random.default_rng(5), input_hw=(32, 40), crop_hw=(24, 32))
    b = augment(s.rgb, s.label, np.random.default_rng(5), input_hw=(32, 40), crop_hw=(24, 32))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_training_is_reproducible():
    samples = _colour_samples(4)
    cfg = _tiny_config(epochs=1, steps_per_epoch=3)
    r1, r2 = train_unet(samples, cfg), train_unet(samples, cfg)
    for p, q in zip(r1.model.state_dict().values(), r2.model.state_dict().values(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    r3 = train_unet(samples, _tiny_config(epochs=1, steps_per_epoch=3, seed=1))
    assert any(
        not torch.equal(p, q) for p, q in zip(r1.model.parameters(), r3.model.parameters(), strict=True)
    )


def test_training_learns_a_toy_task():
    samples = _colour_samples(6)
    cfg = _tiny_config(
        epochs=6, steps_per_epoch=5, batch_size=4, lr=3e-2, unet=UNetConfig(8, 16, 2, stem_stride=2)
    )
    result = train_unet(samples, cfg, validation={"toy": samples[:3]})
    assert np.all(np.isfinite(result.loss)) and result.loss[-1] < 0.5 * result.loss[0]
    assert result.validation["toy"].pixel_accuracy > 0.9


def test_export_is_read_back_by_the_segmenter(tmp_path):
    net = UNet(TINY_UNET).eval()
    info = ModelInfo(
        CLASS_NAMES, (32, 40), (0.5, 0.5, 0.5), (0.25, 0.25, 0.25), version="t", training={"x": 1}
    )
    path = export_onnx(net, tmp_path / "tiny.onnx", info)
    seg = Segmenter(path)
    assert seg.info == ModelInfo.from_metadata(info.to_metadata())
    x = np.random.default_rng(0).standard_normal((3, 3, 32, 40)).astype(np.float32)
    with torch.inference_mode():
        ref = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(seg.run(x), ref, atol=1e-4)
    out = seg.predict(np.zeros((50, 60, 3), np.uint8))[0]
    assert out.class_id.shape == (50, 60)


def test_rugd_folder(shared_data, tmp_path):
    samples = read_rugd(shared_data / "rugd")
    assert len(samples) == 20
    assert all(s.rgb.shape == (550, 688, 3) and s.label.shape == (550, 688) for s in samples)
    assert all(s.label.min() >= 0 for s in samples)  # every RUGD colour is in the palette
    train, val = split_rugd(samples)
    assert sorted(s.name for s in val) == sorted(RUGD_VALIDATION_FRAMES) and len(train) == 16
    with pytest.raises(InputError, match="no images/ subfolder"):
        read_rugd(tmp_path)
    with pytest.raises(InputError, match="not found"):
        read_rugd(shared_data / "rugd", ["nope_00001"])


def test_sample_checks():
    with pytest.raises(InputError, match="does not match"):
        Sample("a", np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5), np.int16))
    with pytest.raises(InputError, match="class ids"):
        Sample("a", np.zeros((4, 4, 3), np.uint8), np.full((4, 4), 40, np.int16))


def test_train_segmentation_model_end_to_end(shared_data, tmp_path):
    sim = _colour_samples(4, seed=1)
    report = train_segmentation_model(
        shared_data / "rugd",
        tmp_path / "m.onnx",
        sim_train=sim[:2],
        sim_validation=sim[2:],
        config=_tiny_config(),
    )
    seg = Segmenter(report.path)
    data = seg.info.training["data"]
    assert data["rugd_validation"] == list(RUGD_VALIDATION_FRAMES) and data["sim_train"] == 2
    assert set(report.scores) == {"rugd", "sim"} and report.scores["rugd"].frames == 4
    # the scores in the metadata (torch) agree with the exported model's (onnxruntime)
    assert seg.info.training["validation"]["sim"]["miou"] == pytest.approx(
        report.scores["sim"].miou, abs=1e-3
    )
    assert evaluate_segmenter(seg, sim[2:]).miou == pytest.approx(report.scores["sim"].miou)
    with pytest.raises(InputError, match="validation frames not in"):
        train_segmentation_model(shared_data / "rugd", tmp_path / "x.onnx", validation_frames=["nope"])


@pytest.mark.slow
def test_cli_reproduces_its_model_byte_for_byte(shared_data, tmp_path):
    import json

    from scenarios.cli import main

    args = [
        "train-segmentation",
        "--rugd",
        str(shared_data / "rugd"),
        "--sim",
        "2",
        "--sim-val",
        "1",
        "--epochs",
        "1",
    ]
    assert main([*args, "-o", str(tmp_path / "a.onnx"), "--report", str(tmp_path / "a.json")]) == 0
    assert main([*args, "-o", str(tmp_path / "b.onnx")]) == 0
    assert (tmp_path / "a.onnx").read_bytes() == (tmp_path / "b.onnx").read_bytes()
    report = json.loads((tmp_path / "a.json").read_text())
    assert set(report["scores"]) == {"rugd", "sim"} and len(report["loss"]) == 1
    info = Segmenter(tmp_path / "a.onnx").info
    assert info.training["data"]["sim_train"] == 2 and info.training["config"]["epochs"] == 1
