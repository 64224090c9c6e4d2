"""Comparing the results of two differently compiled programs.

XLA promises no equal bits between two programs that compute the same function in another way (a
loop unrolled, another batch width, a partitioned program, another loop layout): fusion and the order
of a sum may round differently, and they do on some CPUs. Such tests compare floats to a stated
float32 tolerance (:data:`RTOL`, :data:`ATOL`) and show, in the same test, that a real change (one step
more, another seed) moves the result far beyond it (:func:`assert_moved`). Integers and booleans
(counts, decisions) are compared exactly. Bit-equality stays where the same program runs twice
(resume, repeat, determinism).
"""

import numpy as np

RTOL, ATOL = 1e-5, 1e-6  # float32 rounding, accumulated over a few hundred steps


def assert_same_function(got, want, *, rtol=RTOL, atol=ATOL, err_msg=""):
    """Integers and booleans exactly; floats within ``atol + rtol * |want|`` elementwise."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{err_msg}: shapes {got.shape} and {want.shape}"
    if want.dtype.kind in "biu":
        np.testing.assert_array_equal(got, want, err_msg=err_msg)
    else:
        np.testing.assert_allclose(got, want, rtol=rtol, atol=atol, err_msg=err_msg)


def assert_moved(changed, want, *, rtol=RTOL, atol=ATOL, factor=100.0, err_msg=""):
    """``changed`` differs from ``want`` by more than ``factor`` times the tolerance somewhere."""
    changed, want = np.asarray(changed, np.float64), np.asarray(want, np.float64)
    excess = np.max(np.abs(changed - want) / (atol + rtol * np.abs(want)))
    assert excess > factor, f"{err_msg}: a real change moved the result only {excess:.1f}x the tolerance"
