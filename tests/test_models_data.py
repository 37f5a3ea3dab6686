"""tests/helpers.py: the tiny recording table follows the generator's dataset format."""

from __future__ import annotations

import numpy as np
from helpers import CHANNELS, FACTORS, tiny_table

from simulate.limit import limit_factor


def test_tiny_table_has_the_dataset_columns_and_labels():
    t = tiny_table(units=1, omegas=(157.0,))
    assert set(CHANNELS) <= set(t.columns)
    assert len(t) == len(FACTORS)
    # 0.2 s at 5 kHz = 1000 samples per channel, stored as float32.
    assert all(v.dtype == np.float32 and v.size == 1000 for v in t["P7_z"])
    # beyond_limit follows the generator's rule: wear_factor >= the physics' limit factor.
    assert limit_factor().factor == 8.0
    assert t["beyond_limit"].tolist() == [f >= 8.0 for f in FACTORS]
