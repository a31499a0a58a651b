"""
Sampled signals of a measured log: a uniform time grid, a zero-phase filter, derivatives.

Signals are arrays (N, ...) along axis 0, sampled at ``rate`` [Hz]. The filter
is scipy's (``scipy.signal``, imported on first use: the rest of the core is
numpy only).
"""

import functools
import math

import numpy as np

#: Spacing deviation from the median step above which a log is resampled (fraction).
UNIFORM_TOLERANCE = 0.01


def uniform(t, *signals):
    """
    Return (t, signals..., dt) on a uniform grid of step dt = the median step [s].

    Returned as given when every step is within ``UNIFORM_TOLERANCE`` of dt;
    else each signal (N, k) is linearly interpolated onto t_0 + dt * n.
    """
    step = np.diff(t)
    dt = float(np.median(step))
    if np.all(np.abs(step - dt) <= UNIFORM_TOLERANCE * dt):
        return (t, *signals, dt)
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
    resampled = [np.column_stack([np.interp(grid, t, x[:, i]) for i in range(x.shape[1])])
                 for x in signals]
    return (grid, *resampled, dt)


def central_differences(x, dt):
    """First and second derivatives along axis 0: 5-point central differences (edges 3-point)."""
    d1 = np.gradient(x, dt, axis=0, edge_order=2)
    d2 = np.empty_like(x)
    d2[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt ** 2
    d2[0], d2[-1] = d2[1], d2[-2]
    d1[2:-2] = (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * dt)
    d2[2:-2] = (-x[:-4] + 16.0 * x[1:-3] - 30.0 * x[2:-2] + 16.0 * x[3:-1] - x[4:]) \
        / (12.0 * dt ** 2)
    return d1, d2


def import_filter():
    """Import scipy's filter design and zero-phase filter now (a first import takes ~0.1 s)."""
    from scipy.signal import butter, sosfiltfilt
    return butter, sosfiltfilt


def lowpass(x, rate, cutoff, order):
    """
    Zero-phase Butterworth low-pass of ``x`` (N, ...) sampled at ``rate`` [Hz].

    ``scipy.signal.sosfiltfilt`` (second-order sections of ``order``, forward
    and back; odd extension at the ends, whose transients the caller drops).
    ``ValueError`` when ``cutoff`` [Hz] is not below half the sampling rate.
    """
    nyquist = 0.5 * rate
    if not 0.0 < cutoff < nyquist:
        raise ValueError(f'filter cut-off {cutoff:g} Hz must be below half the sampling rate '
                         f'({nyquist:g} Hz)')
    return import_filter()[1](_butterworth(order, cutoff / nyquist), x, axis=0)


@functools.lru_cache(maxsize=32)
def _butterworth(order, normalised_cutoff):
    """Return a Butterworth low-pass's second-order sections (designed once a cut-off, ~1 ms)."""
    return import_filter()[0](order, normalised_cutoff, output='sos')


def smooth_derivatives(x, rate, cutoff, order=4):
    """First and second derivatives of ``x`` (N, ...) after ``lowpass``: each (N, ...)."""
    return central_differences(lowpass(x, rate, cutoff, order), 1.0 / rate)


def held_to_sampled(tau):
    """
    Return a zero-order-held signal (N, ...) at its sample times: k as (x_k-1 + x_k) / 2.

    A drive holds torque sample k from t_k to t_k+1, so the sample stands for
    t_k + dt/2; the mean of samples k - 1 and k stands for t_k, where the
    positions were sampled. Sample 0 is kept.
    """
    out = np.array(tau, dtype=float)
    out[1:] = 0.5 * (out[1:] + out[:-1])
    return out
