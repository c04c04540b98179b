"""HumanBounds fails closed: every field checked, a clear ValueError naming the field and the value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rsis_gym.state import HumanBounds

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("kwargs, pattern", [
    ({"keep_out_height": -1.0}, r"keep_out_height must be a number > 0 \(inf allowed\), got -1.0"),
    ({"keep_out_height": 0.0}, "keep_out_height must be a number > 0"),
    ({"keep_out_height": NAN}, "keep_out_height must be a number > 0.*nan"),
    ({"keep_out_height": True}, r"keep_out_height must be a real number, got True \(bool\)"),
    ({"max_speed": True}, r"max_speed must be a real number, got True \(bool\)"),
    ({"max_acceleration": np.bool_(True)}, "max_acceleration must be a real number, got .*True"),
    ({"keep_out_radius": False}, "keep_out_radius must be a real number, got False"),
    ({"max_speed": "fast"}, "max_speed must be a real number, got 'fast'"),
    ({"max_speed": None}, "max_speed must be a real number, got None"),
    ({"max_speed": INF}, "max_speed must be a positive finite number, got inf"),
    ({"max_acceleration": NAN}, "max_acceleration must be a positive finite number, got nan"),
    ({"keep_out_radius": -0.1}, "keep_out_radius must be a positive finite number, got -0.1"),
    ({"workspace_low": (NAN, -1.0, 0.0)}, r"workspace_low must be 3 finite numbers .*nan"),
    ({"workspace_high": (1.0, INF, 1.0)}, r"workspace_high must be 3 finite numbers .*inf"),
    ({"workspace_low": (-1.0, -INF, 0.0)}, "workspace_low must be 3 finite numbers"),
    ({"workspace_low": (-1.0, -1.0)}, r"workspace_low must be 3 finite numbers \(x, y, z\)"),
    ({"workspace_high": (1.0, 1.0, 1.0, 1.0)}, "workspace_high must be 3 finite numbers"),
    ({"workspace_high": 1.0}, "workspace_high must be 3 finite numbers"),
    ({"workspace_low": "abc"}, "workspace_low must be 3 finite numbers"),
    ({"workspace_low": (True, -1.0, 0.0)}, r"workspace_low must be a real number, got True \(bool\)"),
    ({"workspace_high": (1.0, "x", 1.0)}, "workspace_high must be a real number, got 'x'"),
    ({"workspace_low": (0.0, 0.0, 2.0)}, "workspace_low .* must be below workspace_high"),
])
def test_bad_bounds_raise_naming_the_field(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        HumanBounds(**kwargs)


def test_valid_bounds_are_normalised_to_floats():
    b = HumanBounds(max_speed=np.float32(1.5), max_acceleration=4, keep_out_height=INF,
                    workspace_low=np.array([-1.0, -1.0, 0.0]), workspace_high=[1, 1, 2])
    assert b.max_speed == pytest.approx(1.5) and type(b.max_speed) is float
    assert type(b.max_acceleration) is float and math.isinf(b.keep_out_height)
    assert b.workspace_low == (-1.0, -1.0, 0.0) and b.workspace_high == (1.0, 1.0, 2.0)
    assert all(type(x) is float for x in b.workspace_low + b.workspace_high)
    hash(b)  # hashable value object (tuples, not arrays)
    assert HumanBounds(keep_out_height=0.8).keep_out_height == 0.8
