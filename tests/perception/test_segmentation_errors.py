"""A model that gives NaN logits is an error, not a uniform mask (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

from perception import ModelError, Segmenter


class _NanSession:
    """Stands for an onnxruntime session whose model outputs NaN."""

    def __init__(self, real):
        self.real = real

    def run(self, names, feeds):
        out = self.real.run(names, feeds)
        return [np.full_like(out[0], np.nan), *out[1:]]


def test_nan_logits_are_a_model_error():
    seg = Segmenter()
    seg._session = _NanSession(seg._session)
    with pytest.raises(ModelError, match="NaN or inf logits"):
        seg.predict(np.zeros((32, 48, 3), np.uint8))
