"""CPG: continuity under command switches, the closed-form steady state, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eventkit.errors import ConfigError
from recorders.cpg import CPG, LATERAL, CPGConfig

DT = 0.002


def run(cpg: CPG, commands) -> np.ndarray:
    return np.array([cpg.step(DT, int(c)) for c in commands])


def test_defaults_are_the_prototypes():
    cfg = CPGConfig()
    assert cfg.frequency_hz == 0.32
    assert cfg.lateral_amplitude_deg == 60.0 and cfg.dorsal_amplitude_deg == 5.0
    assert cfg.phase_lag_rad == pytest.approx(math.pi / 6)
    assert cfg.turn_offset_deg == 7.0
    amp = np.rad2deg(cfg.amplitudes_rad)
    assert amp[-1] == pytest.approx(60.0)  # joint 15 is lateral, at full amplitude
    assert amp[0] == pytest.approx(60.0 * cfg.amplitude_head_ratio)
    lat = amp[LATERAL]
    assert np.all(np.diff(lat) > 0)  # growing head to tail
    assert np.all(amp[~LATERAL] <= 5.0 + 1e-12)
    assert LATERAL.sum() == 8 and LATERAL[0]


def test_targets_continuous_under_command_switches():
    """Random commands switching every tick and every 50 ms: no jump above 1° per tick."""
    rng = np.random.default_rng(0)
    n = int(20 / DT)
    every_tick = rng.choice([-1, 0, 1], n)
    every_slot = np.repeat(rng.choice([-1, 0, 1], n // 25 + 1), 25)[:n]
    full_swing = np.repeat([-1, 1] * 10, n // 20)
    worst = 0.0
    for commands in (every_tick, every_slot, full_swing):
        tg = run(CPG(), commands)
        step = np.degrees(np.abs(np.diff(tg, axis=0))).max()
        worst = max(worst, step)
    # the sinusoid alone moves a tail joint by 60°·2π·0.32 Hz·2 ms = 0.24° per tick
    assert worst < 0.5, worst
    assert worst > 0.2


def test_offset_reaches_the_turn_and_has_no_overshoot():
    cpg = CPG(CPGConfig(start_amplitude=1.0))
    run(cpg, [1] * int(5 / DT))
    off = np.degrees(cpg.state.offset)
    assert off[LATERAL] == pytest.approx(7.0, abs=1e-3)
    assert np.all(off[~LATERAL] == 0)
    history = []
    cpg.reset()
    for _ in range(int(5 / DT)):
        cpg.step(DT, -1)
        history.append(cpg.state.offset[0])
    assert min(history) >= math.radians(-7.0) - 1e-12  # critically damped: no overshoot
    assert history[int(1.56 / DT)] < math.radians(-7.0 * 0.9) + 1e-4  # 90 % after 7.8/a s


def test_steady_state_is_the_closed_form_sinusoid():
    cfg = CPGConfig()
    cpg = CPG(CPGConfig(start_amplitude=1.0))
    tg = run(cpg, [0] * 5000)
    t = DT * np.arange(1, 5001)
    np.testing.assert_allclose(tg, cfg.steady_targets(t), rtol=0, atol=1e-9)
    # from rest, the amplitudes converge to it (double pole at −a/2 = −2.5/s)
    cpg = CPG(cfg)
    tg = run(cpg, [0] * int(12 / DT))
    t = DT * np.arange(1, len(tg) + 1)
    err = np.abs(tg - cfg.steady_targets(t))
    assert err[-500:].max() < 1e-6
    assert err[:500].max() > 0.1


def test_closed_form_has_the_gait_shape():
    cfg = CPGConfig()
    t = np.arange(0, 1 / cfg.frequency_hz, 1e-3)
    tg = cfg.steady_targets(t)
    # lateral joint 15 swings ±60°, dorsal joints at twice the frequency
    assert np.degrees(tg[:, 14]).max() == pytest.approx(60.0, abs=0.01)
    spec = np.abs(np.fft.rfft(tg[:, 1]))
    assert np.argmax(spec[1:]) + 1 == 2
    spec = np.abs(np.fft.rfft(tg[:, 0]))
    assert np.argmax(spec[1:]) + 1 == 1
    # consecutive lateral joints are 2·(π/6) apart: joint 3 lags joint 1 by 60°
    ph = np.angle(np.fft.rfft(tg[:, [0, 2]], axis=0)[1])
    assert math.degrees((ph[0] - ph[1]) % (2 * math.pi)) == pytest.approx(60.0, abs=0.5)


def test_exact_integration_does_not_depend_on_the_step():
    a, b = CPG(), CPG()
    for _ in range(1000):
        a.step(0.002, 1)
    for _ in range(200):
        b.step(0.010, 1)
    np.testing.assert_allclose(a.state.offset, b.state.offset, atol=1e-12)
    np.testing.assert_allclose(a.state.amplitude, b.state.amplitude, atol=1e-12)
    assert a.state.phase == pytest.approx(b.state.phase, abs=1e-9)


def test_deterministic_and_reset_equals_new():
    commands = np.random.default_rng(1).choice([-1, 0, 1], 3000)
    a = CPG()
    first = run(a, commands)
    a.reset()
    again = run(a, commands)
    fresh = run(CPG(), commands)
    assert np.array_equal(first, again) and np.array_equal(first, fresh)


def test_bad_input():
    with pytest.raises(ConfigError):
        CPG().step(DT, 2)
    with pytest.raises(ConfigError):
        CPG().step(0.0, 0)
    with pytest.raises(ConfigError):
        CPGConfig(frequency_hz=0)
    with pytest.raises(ValueError):  # ConfigError is a ValueError
        CPGConfig(amplitude_head_ratio=1.5)
