"""Buffered CasADi calls (cedecouple.simulate.buffers): every kind of argument gives the
numbers of an ordinary call, bit for bit, whether it is copied as it is (an array of the
input's shape or length, a float) or converted first (lists, other shapes of the same
size, integers), and an argument of another size is left to the ordinary call."""

import casadi as ca
import numpy as np
import pytest

from cedecouple.simulate.buffers import Evaluator

T, X, M, R = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("M", 2, 3), ca.SX.sym("r", 1, 4)
#: every entry of every input reaches the output with a weight of its own position
OUT = ca.vertcat(ca.sin(T) * X, ca.vec(ca.mtimes(M, ca.diag(ca.vertcat(1.0, 10.0, 100.0)))),
                 ca.vec(R) * ca.vertcat(1e-3, 1e-2, 1e-1, 1.0))
F = ca.Function("f", [T, X, M, R], [OUT])

t0, x0 = 0.3, np.array([1.5, -2.25, 1e-7])
m0 = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
r0 = np.array([7.0, 8.0, 9.0, 1.0 / 3.0])


def ordinary(*args) -> np.ndarray:
    return np.asarray(F(*args))


ARGUMENTS = {
    "arrays of the inputs' lengths": (t0, x0, m0, r0),
    "numpy float and a column": (np.float64(t0), x0[:, None], m0, r0[None, :]),
    "0-d array, a list, Fortran order": (np.array(t0), list(x0), np.asfortranarray(m0), list(r0)),
    "a transposed view and a strided vector": (t0, np.repeat(x0, 2)[::2], m0.T.copy().T, r0[::-1][::-1]),
    "integers": (0, np.array([1, 2, 3]), np.arange(6).reshape(2, 3), np.arange(4)),
    "a vector of a matrix's size (read row by row)": (t0, x0, m0.ravel(), r0),
}


@pytest.mark.parametrize("name", list(ARGUMENTS))
def test_an_evaluator_gives_the_ordinary_call_bit_for_bit(name):
    args = ARGUMENTS[name]
    ev = Evaluator(F)
    expected = ordinary(*[np.asarray(a, dtype=float).reshape(F.size_in(i), order="C")
                          for i, a in enumerate(args)])
    for _ in range(2):  # a second call writes over the first one's inputs
        got = ev(*args)
        assert got.shape == expected.shape
        assert got.tobytes() == expected.tobytes()
    other = ev(1.25, -x0, 2.0 * m0, r0 + 1.0)  # the result is a copy, not the buffer
    assert got.tobytes() == expected.tobytes() and other.tobytes() != got.tobytes()


def test_an_argument_of_another_size_is_the_ordinary_call():
    ev = Evaluator(F)
    with pytest.raises(RuntimeError):  # as F(...) itself: a (2,) vector for x (3 x 1)
        ev(t0, x0[:2], m0, r0)
    with pytest.raises(RuntimeError):
        ordinary(t0, x0[:2], m0, r0)
    # a float for a vector input: CasADi's own broadcasting of a scalar, not a copy
    got, expected = ev(t0, 2.0, m0, r0), ordinary(t0, 2.0, m0, r0)
    assert got.tobytes() == expected.tobytes()
