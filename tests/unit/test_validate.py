"""Argument checking: precision inference and mixed-width errors (robustray.validate)."""

import numpy as np
import pytest

from robustray import FLOAT32, FLOAT64, InvalidArgument, PrecisionMismatch, resolve_precision
from robustray.validate import as_float_array, as_vectors


@pytest.mark.parametrize("prec", [FLOAT32, FLOAT64])
def test_python_scalars_take_the_working_dtype(prec):
    out = as_float_array(0.1, "tmax", prec)
    assert out.dtype == prec.dtype


def test_float64_scalar_is_not_silently_demoted():
    # np.float64 subclasses Python float; it must be treated as a float64 value.
    with pytest.raises(PrecisionMismatch, match="tmax has dtype float64"):
        as_float_array(np.float64(1.0), "tmax", FLOAT32)
    with pytest.raises(PrecisionMismatch, match="b has dtype float64"):
        resolve_precision(None, a=np.zeros(3, np.float32), b=np.float64(2.0))


def test_integer_arrays_are_refused_with_the_fix():
    with pytest.raises(PrecisionMismatch, match=r"origins.*int64.*astype\(np.float32\)"):
        as_float_array(np.zeros((2, 3), np.int64), "origins", FLOAT32)


def test_shapes_and_types_are_named():
    with pytest.raises(InvalidArgument, match=r"directions=array\(shape=\(4, 2\)"):
        as_vectors(np.zeros((4, 2), np.float32), "directions", FLOAT32)
    with pytest.raises(InvalidArgument, match="must be a numpy array"):
        as_vectors([[0.0, 0.0, 1.0]], "directions", FLOAT32)
    with pytest.raises(InvalidArgument, match="cannot infer the precision"):
        resolve_precision(None, a=1.0)


def test_inference_from_arrays():
    assert resolve_precision(None, a=np.zeros(3, np.float64), b=2.0) is FLOAT64
    assert resolve_precision(FLOAT32, a=np.float32(1)) is FLOAT32


def test_describe_handles_types_and_values():
    from robustray.errors import describe

    assert "a type" in describe(np.float32)
    assert describe(np.zeros((2, 3), np.float32)) == "array(shape=(2, 3), dtype=float32)"
    assert describe(np.float32(1.5)) == "float32(np.float32(1.5))"
