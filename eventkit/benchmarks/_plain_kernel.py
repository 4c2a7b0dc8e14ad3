"""A plain numba kernel of the paper's Algorithm 1, the yardstick of ``eventkit bench snn``
(:func:`eventkit.benchmarks.snn.plain_hough` calls it).

What a user would write in an afternoon: for each event, each of the 180 angles, decay the
neuron's potential since its last input, add the input, fire and clear the 7 x 7
neighbourhood at the threshold. Float potentials and a last-input time per neuron, no
tables, no batching: the network (:class:`eventkit.perception.snn.HoughSNN`) is measured
against it, not compared spike for spike (its arithmetic is exact in integers, this one
rounds in floats).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def plain_hough_kernel(t, x, y, p, n_rho, threshold, decay_per_us, inhibition):
    """Algorithm 1 over the events; returns ``(spikes, checksum)`` (the number of spikes and
    the sum of their ``theta * 1000 + rho``, to see that the work was done)."""
    sin_t = np.sin(np.deg2rad(np.arange(180.0)))
    cos_t = np.cos(np.deg2rad(np.arange(180.0)))
    v = np.zeros((180, n_rho))
    t_last = np.zeros((180, n_rho), np.int64)
    spikes = 0
    checksum = 0
    for i in range(t.shape[0]):
        s = 1.0 if p[i] != 0 else -1.0
        xf, yf, ti = np.float64(x[i]), np.float64(y[i]), t[i]
        for th in range(180):
            rho = int(np.floor(xf * sin_t[th] + yf * cos_t[th] + 0.5))
            if rho < 1 or rho > n_rho:
                continue
            c = rho - 1
            old = v[th, c]
            mag = max(abs(old) - decay_per_us * (ti - t_last[th, c]), 0.0)
            new = (mag if old > 0 else -mag) + s
            t_last[th, c] = ti
            if abs(new) >= threshold:
                spikes += 1
                checksum += th * 1000 + rho
                for a in range(max(th - inhibition, 0), min(th + inhibition, 179) + 1):
                    for b in range(max(c - inhibition, 0), min(c + inhibition, n_rho - 1) + 1):
                        v[a, b] = 0.0
            else:
                v[th, c] = new
    return spikes, checksum
