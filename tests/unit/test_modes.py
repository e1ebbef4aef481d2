"""The modes table of a linearisation: eigenvalues in order and each mode's dominant
variables with their weights."""

from __future__ import annotations

import numpy as np

from laksa_ocp.stability import modes


def test_mode_weights_are_the_normalised_eigenvector_shares_of_each_variable():
    """A coordinate and its rate form one variable; a mode's weights are the shares of
    |v|^2 per variable (coordinate then rate, the variables in order of appearance: the
    same sums in the same order, so equal to the last bit), those above 5 % listed,
    largest first."""
    rng = np.random.default_rng(7)
    names = ["x", "y", "x_dot", "z", "y_dot", "w"]
    A = rng.normal(size=(6, 6))
    lam, table = modes(A, names, time_scale=2.0)
    assert np.all(np.diff(lam.real) <= 0)  # sorted by real part, descending
    eig, V = np.linalg.eig(A)
    order = np.lexsort((-eig.imag, -eig.real))
    np.testing.assert_array_equal(lam, eig[order])
    W = np.abs(V[:, order]) ** 2
    rows = {"x": [0, 2], "y": [1, 4], "z": [3], "w": [5]}
    for k, mode in enumerate(table):
        sums = {g: W[r, k].sum() for g, r in rows.items()}
        total = sum(sums.values())  # the variables' sums added in their order
        shares = {g: v / total for g, v in sums.items()}
        for g, share in mode.dominant_states:
            assert share == shares[g]
        listed = [g for g, _ in mode.dominant_states]
        expected = sorted((g for g in shares if shares[g] > 0.05), key=lambda g: -shares[g])[:3]
        assert listed == expected
        assert mode.eigenvalue == complex(lam[k])
        assert mode.eigenvalue_si == complex(lam[k] / 2.0)
        assert mode.frequency == abs(complex(lam[k] / 2.0))
