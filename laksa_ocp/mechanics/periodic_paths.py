"""Periodic series sampled at equal times: derivatives for prescribed flight paths."""

from __future__ import annotations

import numpy as np


def periodic_derivative(values: np.ndarray, period: float, winding: float = 0.0) -> np.ndarray:
    """Time derivative of a periodic series sampled at ``k period / M`` (FFT).

    ``winding`` is the series' increase over one period (e.g. ``2 pi`` for an angle that
    turns once); the linear trend is removed before and added back after.
    """
    M = values.shape[0]
    t = np.arange(M) * period / M
    trend = winding * t / period
    spectrum = np.fft.rfft(values - trend)
    k = np.fft.rfftfreq(M, d=period / M) * 2 * np.pi
    if M % 2 == 0:
        spectrum[-1] = 0.0  # the Nyquist mode has no derivative
    return np.fft.irfft(1j * k * spectrum, n=M) + winding / period
