"""The row-wise shortcuts of the fan builder give the numpy formulas they replace, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from harness.families._scenes import _min_arcsin, _sum_rows


@pytest.mark.parametrize("k", [3, 5, 7, 8, 9, 15, 16, 17, 24, 31, 32, 40, 127])
def test_sum_rows_is_numpy_sum(k):
    rng = np.random.default_rng(k)
    x = rng.standard_normal((k, 4000)) * 10.0 ** rng.integers(-20, 20, (k, 4000))
    x[:, :40] = 0.0
    x[1::2, :20] *= -1.0  # columns of signed zeros
    x[:, 40:50] = -0.0
    x[0, 50:60] = np.inf
    x[-1, 55:65] = np.nan
    ref = np.sum(np.ascontiguousarray(x.T), axis=1)
    assert _sum_rows(x).tobytes() == ref.tobytes()


@pytest.mark.parametrize("k", [3, 6, 32])
def test_min_arcsin_is_min_of_arcsin(k):
    rng = np.random.default_rng(100 + k)
    n = 20000
    x = rng.uniform(0.0, 1.0, (k, n)) ** 3
    x[:, :100] = x[:1, :100]  # ties
    x[1, 100:200] = np.nextafter(x[0, 100:200], 2.0)  # one ulp apart
    x[1, 200:300] = x[0, 200:300] * (1 + 2.0**-41)  # inside the window
    x[2, 300:400] = x[0, 300:400] * (1 + 2.0**-39)  # just outside it
    x[0, 400:450] = 0.0
    x[1, 450:500] = -0.0
    x[0, 500:550] = np.nan
    x[:, 550:600] = 1.0 + rng.uniform(0.0, 1e-15, (k, 50))  # clipped to 1
    x[0, 600:650] = 1.0 - 2.0**-45  # slope of arcsin near 1
    x[1, 600:650] = 1.0 + 2.0**-30
    ref = np.min(np.arcsin(np.clip(x, 0.0, 1.0)), axis=0)
    assert _min_arcsin(x).tobytes() == ref.tobytes()
