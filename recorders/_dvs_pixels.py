"""The DVS emulator's per-pixel loop: the numba kernel and its plain-Python reference.

Private to :mod:`recorders.dvs` (docs/dvs.md, "Implementation"): both take flat arrays and
give the same events and state, bit for bit (tested).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _pixel_events_kernel(l0, l1, delta, blind, theta_on, theta_off, leak, t0, dt_us,
                         refractory_us, shot_pix, shot_t, shot_p):
    """Events of every pixel between two frames (the model in :mod:`recorders.dvs`).

    Flat arrays over the pixels (row-major): ``l0``, ``l1`` the low-passed log intensity at
    ``t0`` and ``t0 + dt_us``; ``delta`` (D at ``t0``, updated to D at ``t1``) and ``blind``
    (refractory end, absolute µs, updated) are state; ``leak`` is the reference's drift,
    ln units per µs. Shot noise: ``shot_pix`` sorted, ``shot_t`` (µs after ``t0``, in
    ``(0, dt_us]``) ascending within a pixel, ``shot_p``.

    Inside the interval times are floats relative to ``t0`` and D is linear in time.
    Whether the pixel fires is decided from D's value at the end of the interval, then the
    crossing time is solved on the line and clipped into ``[tc, dt]``. A pixel released
    from its refractory period with ``|D|`` already past a threshold fires at the release
    time. An event's output time is its time rounded to the nearest µs and clipped to
    ``[1, dt_us]`` (so ``t0 < t <= t1``). A shot-noise event earlier than the next crossing
    goes first; a crossing wins a tie.

    Returns ``(t, pixel, p)``: pixel-major, in time order within a pixel.
    """
    n = l0.shape[0]
    dt = np.float64(dt_us)
    t0f = np.float64(t0)
    refr = np.float64(refractory_us)
    nshot = shot_pix.shape[0]
    cap = 1024
    out_t = np.empty(cap, np.int64)
    out_pix = np.empty(cap, np.int64)
    out_p = np.empty(cap, np.uint8)
    k = 0
    j = 0
    for i in range(n):
        th_on = theta_on[i]
        th_off = theta_off[i]
        lk = leak[i]
        dl = l1[i] - l0[i]
        a = dl / dt + lk
        d = delta[i]
        tc = 0.0  # D = d at time tc
        fresh = True  # tc = 0 and d is still the value carried over from t0
        bu = blind[i] - t0f
        while True:
            if bu > tc:  # refractory: D follows the input, nothing fires before bu
                if bu > dt:
                    d = d + (dl + lk * dt) if fresh else d + a * (dt - tc)
                    break
                d = d + a * (bu - tc)
                tc = bu
                fresh = False
            while j < nshot and shot_pix[j] == i and shot_t[j] < tc:
                j += 1  # shot noise during the refractory period is dropped
            ts = np.inf
            if j < nshot and shot_pix[j] == i:
                ts = shot_t[j]
            tx = np.inf
            px = np.uint8(0)
            d_end = d
            if d >= th_on:  # only just released from the refractory period
                tx = tc
                px = np.uint8(1)
            elif d <= -th_off:
                tx = tc
            else:
                d_end = d + (dl + lk * dt) if fresh else d + a * (dt - tc)
                if d_end >= th_on:
                    px = np.uint8(1)
                    tx = tc + (th_on - d) / a if a > 0.0 else dt
                elif d_end <= -th_off:
                    tx = tc + (-th_off - d) / a if a < 0.0 else dt
                if tx != np.inf:
                    if tx > dt:
                        tx = dt
                    if tx < tc:
                        tx = tc
            if ts < tx:
                te = ts
                p = shot_p[j]
                j += 1
            elif tx != np.inf:
                te = tx
                p = px
            else:
                d = d_end
                break
            if k == cap:
                cap *= 2
                nt = np.empty(cap, np.int64)
                npx = np.empty(cap, np.int64)
                npp = np.empty(cap, np.uint8)
                nt[:k] = out_t[:k]
                npx[:k] = out_pix[:k]
                npp[:k] = out_p[:k]
                out_t = nt
                out_pix = npx
                out_p = npp
            r = math.floor(te + 0.5)
            if r < 1.0:
                r = 1.0
            if r > dt:
                r = dt
            out_t[k] = t0 + np.int64(r)
            out_pix[k] = i
            out_p[k] = p
            k += 1
            d = 0.0  # the reference is the log intensity at the event
            tc = te
            fresh = False
            if refr > 0.0:
                bu = te + refr
                blind[i] = t0f + bu
        delta[i] = d
        while j < nshot and shot_pix[j] == i:
            j += 1
    return out_t[:k], out_pix[:k], out_p[:k]


def _pixel_events_python(l0, l1, delta, blind, theta_on, theta_off, leak, t0, dt_us,
                         refractory_us, shot_pix, shot_t, shot_p):
    """Plain-Python reference of :func:`_pixel_events_kernel`: same contract, same output.

    One pixel at a time, one event at a time, with Python floats and lists. ``D(t)`` is a
    line through ``(now, d)``; the pixel's next event is the earliest of: its release from
    the refractory period if ``|D|`` is past a threshold then, its next threshold crossing,
    its next shot-noise event. After it ``D = 0`` and the refractory period starts.
    """
    dt = float(dt_us)
    t0f = float(t0)
    refr = float(refractory_us)
    shots: dict[int, list[tuple[float, int]]] = {}
    for q, ts, ps in zip(shot_pix.tolist(), shot_t.tolist(), shot_p.tolist(), strict=True):
        shots.setdefault(q, []).append((ts, ps))
    events: list[tuple[int, int, int]] = []
    for i, (a0, a1, d, b, on, off, lk) in enumerate(zip(
            l0.tolist(), l1.tolist(), delta.tolist(), blind.tolist(), theta_on.tolist(),
            theta_off.tolist(), leak.tolist(), strict=True)):
        change = a1 - a0
        slope = change / dt + lk
        pending = list(shots.get(i, []))
        now = 0.0  # D(now) = d
        carried = True  # now = 0 and d is the value carried over from t0

        def at_end(d, now, carried, change=change, slope=slope, lk=lk):
            # D at the end of the interval, if nothing happens before
            return d + (change + lk * dt) if carried else d + slope * (dt - now)

        release = b - t0f
        while True:
            if release > now:  # refractory
                if release > dt:
                    d = at_end(d, now, carried)
                    break
                d, now, carried = d + slope * (release - now), release, False
            pending = [s for s in pending if s[0] >= now]  # noise while refractory is lost
            if d >= on or d <= -off:
                crossing = (now, 1 if d >= on else 0)
            else:
                crossing = None
                d_end = at_end(d, now, carried)
                if d_end >= on:
                    tx = now + (on - d) / slope if slope > 0.0 else dt
                    crossing = (max(min(tx, dt), now), 1)
                elif d_end <= -off:
                    tx = now + (-off - d) / slope if slope < 0.0 else dt
                    crossing = (max(min(tx, dt), now), 0)
            if pending and (crossing is None or pending[0][0] < crossing[0]):
                when, pol = pending.pop(0)
            elif crossing is not None:
                when, pol = crossing
            else:
                d = d_end
                break
            r = min(max(math.floor(when + 0.5), 1), dt_us)
            events.append((t0 + r, i, pol))
            d, now, carried = 0.0, when, False
            if refr > 0.0:
                release = when + refr
                blind[i] = t0f + release
        delta[i] = d
    out_t = np.array([e[0] for e in events], dtype=np.int64)
    out_pix = np.array([e[1] for e in events], dtype=np.int64)
    out_p = np.array([e[2] for e in events], dtype=np.uint8)
    return out_t, out_pix, out_p
