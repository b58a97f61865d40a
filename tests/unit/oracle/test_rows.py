"""The column-by-column row reductions give numpy's answers (harness.oracle._rows)."""

from __future__ import annotations

import numpy as np
import pytest

from harness.oracle._rows import row_all, row_any, row_max, row_min

_SPECIALS = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 1.0, -1.0, 5e-324])


def _arrays():
    rng = np.random.default_rng(7)
    for trial in range(600):
        n, k = int(rng.integers(0, 25)), int(rng.integers(1, 20))  # long rows go to numpy
        if trial % 3 == 2:
            yield rng.integers(-3, 4, (n, k))
            continue
        x = rng.choice(_SPECIALS, (n, k)) if trial % 2 else rng.standard_normal((n, k))
        yield x.astype(np.float32 if trial % 3 else np.float64)
    yield np.zeros(4)  # 1-D: numpy's reduction, which refuses axis 1
    yield np.zeros((3, 0))


@pytest.mark.parametrize(
    ("ours", "numpys"),
    [(row_max, np.max), (row_min, np.min)],
    ids=["max", "min"],
)
def test_extremes_are_numpys_up_to_the_sign_of_a_zero(ours, numpys):
    for x in _arrays():
        try:
            want = numpys(x, axis=1)
        except (ValueError, np.exceptions.AxisError) as exc:
            with pytest.raises(type(exc)):
                ours(x)
            continue
        got = ours(x)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert np.array_equal(got, want, equal_nan=True)
        if got.dtype.kind == "f":
            nonzero = got != 0
            assert np.array_equal(np.signbit(got[nonzero]), np.signbit(want[nonzero]))


@pytest.mark.parametrize(
    ("ours", "numpys"), [(row_all, np.all), (row_any, np.any)], ids=["all", "any"]
)
def test_all_and_any_are_numpys(ours, numpys):
    for x in _arrays():
        for m in (x, x > 0.3):
            try:
                want = numpys(m, axis=1)
            except np.exceptions.AxisError:
                with pytest.raises(np.exceptions.AxisError):
                    ours(m)
                continue
            got = ours(m)
            assert got.dtype == want.dtype and np.array_equal(got, want)
