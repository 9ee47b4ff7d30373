"""Legends of the viewer's false-colour and scalar images, and the hole
colour (vizlf.viz.channels)."""

import numpy as np
import pytest

from vizlf.errors import VizlfError
from vizlf.shading import encode_srgb8
from vizlf.viz.channels import (channel_legend, heat_legend, heat_rgb, hole_color,
                                scalar_to_rgb)


def test_depth_legend_states_the_range_the_ramp_spans():
    values = np.array([2.0, 3.5, 7.25, np.nan])
    valid = np.array([True, True, False, True])
    legend = channel_legend("depth", values, valid)
    assert (legend.low, legend.high) == ("2 (near)", "3.5 (far)")
    rgb = scalar_to_rgb(values, valid, invert=True)
    # Its ends are the colours of the nearest and farthest shown values.
    np.testing.assert_array_equal(legend.ramp[0], rgb[0])
    np.testing.assert_array_equal(legend.ramp[-1], rgb[1])
    assert legend.swatches[0][0] == "empty" and not legend.swatches[0][1].any()


def test_fixed_ramps_colours_keys_and_unknown_names():
    assert channel_legend("radiance") is None and channel_legend("kd") is None
    n = channel_legend("normal_y")
    np.testing.assert_array_equal(n.ramp, scalar_to_rgb(np.array([-1.0, 1.0]), lo=-1.0,
                                                        hi=1.0))
    assert (n.low, n.high) == ("-1", "+1")
    assert channel_legend("cells").title.startswith("cells: one colour per cell id")
    with pytest.raises(VizlfError, match="channel: unknown display channel 'alpha'"):
        channel_legend("alpha")


def test_heat_legend_is_the_heat_map_of_its_range():
    legend = heat_legend(12.0)
    np.testing.assert_array_equal(legend.ramp[[0, -1]],
                                  heat_rgb(np.array([0.0, 12.0]), np.ones(2, bool), 12.0))
    assert legend.high == "12+"


@pytest.mark.parametrize("colors", [
    [[0.8, 0.3, 0.2], [0.2, 0.5, 0.9]],            # the default scene's red and blue
    [[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0]],  # saturated candidates taken
])
def test_hole_colour_is_far_from_every_scene_colour_at_every_shade(colors):
    background = encode_srgb8(np.array([0.1, 0.1, 0.12]))
    hole = hole_color(colors, background).astype(float)
    for c in np.asarray(colors):
        for k in np.linspace(0.1, 1.0, 10):
            assert np.linalg.norm(hole - encode_srgb8(c * k)) > 100
    assert np.linalg.norm(hole - background) > 100
