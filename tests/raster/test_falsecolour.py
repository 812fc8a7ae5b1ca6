"""False-colour pictures: the colour is the scale's at each value, iso-lines at the ticks,
NaN grey, the scale beside the picture."""

import numpy as np

from radiosity.raster.falsecolour import colour_scale, false_colour, grid_picture, nice_ticks


def test_ticks_are_round_and_inside_the_range():
    t = nice_ticks(213.0, 498.0)
    assert t.min() >= 213 and t.max() <= 498 and len(t) >= 3
    step = np.diff(t)
    assert np.allclose(step, step[0]) and step[0] in (20, 50, 100)
    lt = nice_ticks(3.0, 700.0, "log")
    assert set(lt) <= {5, 10, 20, 50, 100, 200, 500} and len(lt) >= 4


def test_pixels_take_the_scale_colour_of_their_value_and_nan_is_grey():
    v = np.tile(np.linspace(0.0, 100.0, 64), (40, 1))
    v[:5, :5] = np.nan
    img = false_colour(v, unit="lx", vmin=0.0, vmax=100.0, isolines=False)
    assert img.shape[0] >= 40 and img.shape[1] > 64          # the scale sits to the right
    expected = np.round(colour_scale(v[20] / 100.0) * 255)
    assert np.abs(img[20, :64].astype(float) - expected).max() <= 1
    grey = img[2, 2]
    assert grey[0] == grey[1] == grey[2]
    # colours along the scale differ from end to end (a readable scale)
    assert np.abs(colour_scale(0.0) - colour_scale(1.0)).sum() > 0.5


def test_isolines_darken_only_where_the_field_crosses_a_tick():
    v = np.tile(np.linspace(0.0, 100.0, 101), (10, 1))       # ticks every 20 (0..100)
    plain = false_colour(v, vmin=0.0, vmax=100.0, isolines=False)[:10, :101].astype(float)
    lined = false_colour(v, vmin=0.0, vmax=100.0)[:10, :101].astype(float)
    dark = np.nonzero((lined.sum(axis=2) < 0.5 * plain.sum(axis=2)).all(axis=0))[0]
    ticks = (0, 20, 40, 60, 80, 100)
    # each dark column is the first past a tick: a tick lies in [v[k-1], v[k])
    assert len(dark) >= 4
    assert all(any(v[0, k - 1] <= t < v[0, k] for t in ticks) for k in dark)


def test_grid_picture_has_a_square_per_point():
    g = np.array([[100.0, 200.0, 300.0], [150.0, np.nan, 350.0]])
    img = grid_picture(g, cell=40, unit="lx")
    assert img.shape[0] >= 80 and img.shape[1] >= 120
    # the dropped point's square is grey
    sq = img[45:75, 45:75].reshape(-1, 3)
    assert np.all(sq[:, 0] == sq[:, 1]) and np.all(sq[:, 1] == sq[:, 2])
