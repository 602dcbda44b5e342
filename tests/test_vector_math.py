"""The branch-free exp of approxlab.vector_math against numpy's (libm's) exp."""

import numpy as np
import pytest
from numba import njit

from approxlab.vector_math import FTZ_THRESHOLD, exp_ftz, exp_inplace


@pytest.mark.parametrize("lo, hi", [(-1.0, 1.0), (-60.0, 0.0), (-708.0, 709.7)])
def test_exp_within_two_ulps_of_numpy(lo, hi):
    x = np.random.default_rng(3).uniform(lo, hi, 1_000_000)
    got = exp_inplace(x.copy())
    ref = np.exp(x)
    rel = np.abs(got - ref) / ref
    # Cephes' peak error is 2.1e-16 and libm's < 1 ulp: their difference stays below 2 ulps.
    assert rel.max() < 4.5e-16


def test_exp_subnormal_range_and_boundaries():
    x = np.random.default_rng(4).uniform(-745.2, -700.0, 200_000)
    got = exp_inplace(x.copy())
    ref = np.exp(x)
    normal = ref >= np.finfo(np.float64).tiny
    assert np.max(np.abs(got[normal] - ref[normal]) / ref[normal]) < 4.5e-16
    # subnormal results: one rounding, so within one unit of the smallest subnormal
    assert np.max(np.abs(got[~normal] - ref[~normal])) <= 5e-324


def test_exp_special_values_match_numpy():
    x = np.array(
        [np.nan, np.inf, -np.inf, 0.0, -0.0, 709.78, 709.79, 710.0, 1e300, -745.13, -745.14, -746.0,
         -1e300, 1e-300, -1e-300, 1.0]
    )  # fmt: skip
    with np.errstate(over="ignore"):
        ref = np.exp(x)
    got = exp_inplace(x.copy())
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    finite = ~np.isnan(ref)
    np.testing.assert_allclose(got[finite], ref[finite], rtol=4.5e-16, atol=0.0)


def test_exp_inplace_rejects_arrays_it_cannot_overwrite():
    with pytest.raises(ValueError) as err:
        exp_inplace(np.zeros(4, dtype=np.float32))
    assert str(err.value) == (
        "The 'values' of exp_inplace must be a C-contiguous float64 array; got dtype float32, "
        "C-contiguous True."
    )
    with pytest.raises(ValueError, match="C-contiguous False"):
        exp_inplace(np.zeros((4, 4))[:, ::2])


@njit
def _exp_ftz_array(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = exp_ftz(x[i])
    return out


def test_exp_ftz_is_exp_bit_for_bit_above_the_threshold():
    rng = np.random.default_rng(5)
    x = np.concatenate(
        [rng.uniform(FTZ_THRESHOLD, 709.78, 500_000), rng.uniform(-30.0, 0.0, 500_000),
         [FTZ_THRESHOLD, -0.0, 0.0, 709.78, 709.782712893383973096]]
    )  # fmt: skip
    np.testing.assert_array_equal(_exp_ftz_array(x), exp_inplace(x.copy()))


def test_exp_ftz_flushes_below_the_threshold_only():
    below = np.array([np.nextafter(FTZ_THRESHOLD, -np.inf), -707.0, -745.2, -1e4, -np.inf])
    np.testing.assert_array_equal(_exp_ftz_array(below), 0.0)
    # what is flushed is below 2.6e-307, i.e. 1.2e14 times the smallest subnormal at most
    assert np.exp(FTZ_THRESHOLD) < 2.6e-307
    special = np.array([np.nan, np.inf, 709.79, 1e300])
    got = _exp_ftz_array(special)
    assert np.isnan(got[0]) and np.all(got[1:] == np.inf)
