"""Trajectory persistence and named access."""

from __future__ import annotations

import numpy as np

import laksa_ocp as lk


def test_save_load_roundtrip_open_format(tmp_path):
    prob = lk.load_problem("kite_surf/pull_up")
    tr = prob.simulate(end=0.5, step=0.05)
    path = tr.save(tmp_path / "traj.npz")
    with np.load(path, allow_pickle=False) as raw:  # plain arrays, no pickle
        assert "signal/tension_B+" in raw.files
    back = lk.Trajectory.load(path)
    assert back.state_names == tr.state_names and back.units["tension_B+"] == "N"
    for k in tr.names:
        assert np.array_equal(back[k], tr[k])
    assert np.array_equal(back.t, tr.t)


def test_interpolation_and_units():
    prob = lk.load_problem("kite_surf/pull_up")
    tr = prob.simulate(end=1.0, step=0.1)
    mid = tr.at(0.5 * (tr.t[3] + tr.t[4]))
    assert np.isclose(mid["gamma"], 0.5 * (tr["gamma"][3] + tr["gamma"][4]))
    assert mid["position_G"].shape == (3,)
    assert tr.units["altitude"] == "m" and tr.units["gamma_dot"] == "rad/s"
    # SI conversion of a rate: rad/s = (rad per tau) / (s per tau)
    assert np.allclose(tr["gamma_dot"], tr.y[:, 6] / tr.time_scale)
