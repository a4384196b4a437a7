"""Figure helpers."""

import numpy as np

from tiebot.render.views import crop_around


def test_crop_around_keeps_the_points_and_fits_the_size():
    img = np.zeros((480, 640, 3), np.uint8)
    img[200:220, 100:300] = 255  # a white bar
    out = crop_around(img, np.array([[100, 200], [299, 219]]), size=(400, 300), margin=0)
    assert out.shape == (300, 400, 3)
    # The bar fills the width (scaled 2x) and 40 rows; below it the white padding.
    assert out[:40].mean() > 250 and out[:, :400].shape[1] == 400
    assert out[45:].min() == 255  # padding
    # Points outside the image are clipped, not an error.
    assert crop_around(img, np.array([[-50, -50], [2000, 900]])).shape == (300, 400, 3)
    assert crop_around(img, np.zeros((0, 2))).shape == (300, 400, 3)
