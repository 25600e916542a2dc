"""The JPEG encoder child gives the bytes encode_jpeg gives here, and its errors."""

import numpy as np
import pytest

from grasplook.video.encoder import EncoderProcess
from grasplook.video.jpeg import encode_jpeg


def test_the_child_encodes_as_this_process_does_and_reports_bad_frames():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 255, (480, 848, 3), dtype=np.uint8)
    encoder = EncoderProcess()
    try:
        got = encoder.encode(image, quality=70, max_width_px=640, rgb=True)
        assert got == encode_jpeg(image, quality=70, max_width_px=640, rgb=True)
        with pytest.raises(ValueError, match="uint8"):
            encoder.encode(image.astype(np.float32))
        assert encoder.encode(image[:64, :64], quality=90)[:2] == b"\xff\xd8"  # still serving after an error
    finally:
        encoder.close()
