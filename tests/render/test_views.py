"""Figure helpers."""

import numpy as np

from tiebot.render.views import closeups, crop_around, tile_size


def test_crop_around_keeps_the_points_and_fills_the_tile_with_image():
    img = np.zeros((480, 640, 3), np.uint8)
    img[200:220, 100:300] = 255  # a white bar on black
    out = crop_around(img, np.array([[100, 200], [299, 219]]), size=(400, 300), margin=0)
    assert out.shape == (300, 400, 3)
    # The window is widened to 4:3 with more of the image (black), not white padding: the bar
    # (200 x 20 px, scaled 2x) spans the width in 40 rows around the middle.
    bright = np.nonzero(out.mean(axis=(1, 2)) > 128)[0]
    assert 35 <= len(bright) <= 45 and abs(bright.mean() - 150) < 3
    assert out[:100].max() == 0 and out[200:].max() == 0
    assert (out[bright[len(bright) // 2]] > 250).all(axis=1).mean() > 0.95
    # Points outside the image are clipped, not an error.
    assert crop_around(img, np.array([[-50, -50], [2000, 900]])).shape == (300, 400, 3)
    assert crop_around(img, np.zeros((0, 2))).shape == (300, 400, 3)


def test_crop_around_pads_only_where_the_image_ends():
    img = np.zeros((100, 100, 3), np.uint8)
    out = crop_around(img, np.array([[0, 0], [99, 99]]), size=(400, 300), margin=0)
    # A square image in a 4:3 tile: 300 x 300 of image, then white.
    assert out[:, :300].max() == 0 and out[:, 301:].min() == 255


def test_tile_size_and_closeups_share_one_size():
    wide = np.array([[0, 0], [580, 40]])
    assert tile_size(wide) == (640, 160)  # clipped to the lowest tile
    assert tile_size(np.array([[0, 0], [100, 400]])) == (640, 480)
    img = np.zeros((480, 640, 3), np.uint8)
    tiles = [(img, wide, "a"), (img, wide + [0, 300], "b")]
    # One window over both (340 px tall with the margin's 60: 640 x 400), or each its own (low).
    for shared, height in ((True, 400), (False, 160)):
        out = closeups(tiles, shared_window=shared)
        assert len(out) == 2 and out[0].shape == out[1].shape == (height, 640, 3)
    assert closeups([]) == []
