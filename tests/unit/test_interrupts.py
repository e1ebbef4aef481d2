"""Ctrl-C inside CVODES is told from an integrator failure (laksa_ocp.interrupts).

CasADi turns the ``KeyboardInterrupt`` raised by Python's handler inside its interrupt check
into a plain ``RuntimeError`` whose text does not mention the interrupt, so without the
record every ``except RuntimeError`` around an integrator took Ctrl-C for a failure.
"""

import os
import signal
import threading

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp import interrupts


def _stiff_integrator(**opts):
    x = ca.SX.sym("x", 2)
    ode = {"x": x, "ode": ca.vertcat(x[1], -1e3 * x[0])}
    return ca.integrator("F", "cvodes", ode, 0.0, np.linspace(0.0, 2e4, 50), opts)


def _interrupt_after(seconds: float) -> threading.Timer:
    timer = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    return timer


def test_sigint_inside_cvodes_is_an_interrupt_not_a_failure():
    F = _stiff_integrator(max_num_steps=10**9)  # runs for many seconds if not interrupted
    previous = signal.getsignal(signal.SIGINT)
    with interrupts.recorded():
        _interrupt_after(0.3)
        with pytest.raises(RuntimeError) as caught:  # what CasADi raises: no word of Ctrl-C
            F(x0=[1.0, 0.0])
        assert "KeyboardInterrupt" not in str(caught.value)
        with pytest.raises(KeyboardInterrupt):
            interrupts.failure_text(caught.value)
    assert signal.getsignal(signal.SIGINT) is previous  # restored


def test_a_real_failure_is_reported_with_its_last_line():
    F = _stiff_integrator(max_num_steps=5)
    with interrupts.recorded():
        with pytest.raises(RuntimeError) as caught:
            F(x0=[1.0, 0.0])
        text = interrupts.failure_text(caught.value)  # no SIGINT: no KeyboardInterrupt
    assert text == str(caught.value).strip().splitlines()[-1]


def test_simulate_passes_ctrl_c_on():
    prob = lk.load_problem("kite_acrobat/example")
    with interrupts.recorded():
        _interrupt_after(0.5)
        with pytest.raises(KeyboardInterrupt):
            prob.simulate(end=1e6)  # minutes of flight without the interrupt


def test_casadis_echo_of_the_interrupt_is_held_back(capsys):
    """CasADi writes "rhs failed: KeyboardInterrupt" to ``sys.stderr`` when the SIGINT lands
    inside CVODES; inside ``recorded`` nothing written after the SIGINT reaches the stream
    (the command line ends with its own single line), and before it everything does."""
    F = _stiff_integrator(max_num_steps=10**9)
    with interrupts.recorded():
        print("before", file=__import__("sys").stderr)
        _interrupt_after(0.3)
        with pytest.raises(RuntimeError):
            F(x0=[1.0, 0.0])
    err = capsys.readouterr().err
    assert err == "before\n", err
