"""DelayBuffer against a hand-built history."""
import numpy as np
import pytest

from tongue_fem.control.delay_buffer import DelayBuffer, DelayBufferError, capacity_for


def signal(t):
    """Two channels, known values and derivatives."""
    return np.array([np.sin(7.0 * t) + 2.0, 0.3 * t * t - t])


def dsignal(t):
    return np.array([7.0 * np.cos(7.0 * t), 0.6 * t - 1.0])


def fill(buf, times):
    for t in times:
        buf.push(t, signal(t))


def test_exact_at_stored_times_and_k_steps_old_with_wraparound():
    dt = 1e-3
    times = np.arange(200) * dt            # 200 pushes into 16 slots: wraps many times
    buf = DelayBuffer(16, 2)
    fill(buf, times)
    assert len(buf) == 16 and buf.overwritten
    t_now = times[-1]
    for k in range(0, 15):
        got = buf.sample(t_now - k * dt)
        np.testing.assert_array_equal(got, signal(times[-1 - k]))  # bit-exact k-steps-old sample
    ts, vs = buf.history()
    np.testing.assert_array_equal(ts, times[-16:])
    np.testing.assert_array_equal(vs, np.array([signal(t) for t in times[-16:]]))


def test_delay_zero_and_one_step():
    buf = DelayBuffer(4, 2)
    fill(buf, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(buf.sample(0.2), signal(0.2))      # delay 0: newest
    np.testing.assert_array_equal(buf.sample(0.2 - 0.1), signal(0.1))  # one step
    # after the newest: no extrapolation
    np.testing.assert_array_equal(buf.sample(5.0), signal(0.2))


def test_linear_interpolation_for_non_multiple_delay():
    dt = 1e-3
    times = np.arange(50) * dt
    buf = DelayBuffer(64, 2)
    fill(buf, times)
    tq = times[-1] - 2.4 * dt               # between samples -3 and -2
    a, b = signal(times[-3]), signal(times[-4])
    w = (tq - times[-4]) / dt
    np.testing.assert_allclose(buf.sample(tq), b + w * (a - b), rtol=0, atol=1e-14)
    # and it is close to the signal itself (linear interpolation error ~ dt^2)
    np.testing.assert_allclose(buf.sample(tq), signal(tq), atol=50 * dt * dt)


def test_before_first_sample_returns_rest_posture_and_zero_rate():
    buf = DelayBuffer(8, 2)
    fill(buf, [0.0, 0.01])
    np.testing.assert_array_equal(buf.sample(-0.015), signal(0.0))
    np.testing.assert_array_equal(buf.rate(-0.015), np.zeros(2))


def test_changing_dt_history():
    # steps of 1 ms, then 0.25 ms, then 2 ms: every stored time is exact, in-between is linear
    times = np.concatenate([np.arange(0, 0.02, 1e-3), 0.02 + np.arange(0, 0.01, 2.5e-4), 0.03 + np.arange(0, 0.02, 2e-3)])
    buf = DelayBuffer(512, 2)
    fill(buf, times)
    for t in times[::3]:
        np.testing.assert_array_equal(buf.sample(t), signal(t))
    for t in (0.0153, 0.02517, 0.0361, 0.0469):
        i = np.searchsorted(times, t) - 1
        w = (t - times[i]) / (times[i + 1] - times[i])
        np.testing.assert_allclose(buf.sample(t), (1 - w) * signal(times[i]) + w * signal(times[i + 1]), atol=1e-14)


def test_rate_central_difference_non_uniform():
    # a quadratic is differentiated exactly by the non-uniform 3-point formula
    times = np.array([0.0, 0.001, 0.0013, 0.0030, 0.0034, 0.0050])
    buf = DelayBuffer(16, 1)
    for t in times:
        buf.push(t, [3.0 * t * t - 2.0 * t + 1.0])
    for i in (1, 2, 3, 4):
        assert buf.rate(times[i])[0] == pytest.approx(6.0 * times[i] - 2.0, abs=1e-10)
    # between samples: linear interpolation of the node rates, still exact for a quadratic
    t = 0.5 * (times[2] + times[3])
    assert buf.rate(t)[0] == pytest.approx(6.0 * t - 2.0, abs=1e-10)
    # newest sample: backward difference
    assert buf.rate(times[-1])[0] == pytest.approx((buf.values(-1)[0] - buf.values(-2)[0]) / (times[-1] - times[-2]))


def test_rate_smooth_signal_and_window():
    dt = 2e-4
    times = np.arange(400) * dt
    buf = DelayBuffer(128, 2)
    fill(buf, times)
    tq = times[-1] - 0.0123
    np.testing.assert_allclose(buf.rate(tq), dsignal(tq), rtol=0, atol=5e-3)
    np.testing.assert_allclose(buf.rate(tq, h=2e-3), dsignal(tq), rtol=0, atol=5e-2)


def test_out_of_buffer_raises_naming_delay_and_capacity():
    dt = 1e-3
    buf = DelayBuffer(10, 2, delay=0.015)
    fill(buf, np.arange(100) * dt)
    with pytest.raises(DelayBufferError) as e:
        buf.sample(0.099 - 0.015)
    msg = str(e.value)
    assert "0.015" in msg and "10 samples" in msg
    # within capacity works
    buf.sample(0.099 - 0.008)


def test_capacity_for_serves_the_delay():
    for delay, dt in ((0.015, 1e-3), (0.02, 3e-4), (0.0, 1e-3), (0.0101, 1e-3)):
        cap = capacity_for(delay, dt, margin=0)
        buf = DelayBuffer(cap, 2)
        times = np.arange(1000) * dt
        fill(buf, times)
        buf.sample(times[-1] - delay)           # must not raise
        buf.rate(times[-1] - delay)


def test_push_same_time_replaces_and_backwards_raises():
    buf = DelayBuffer(4, 1)
    buf.push(0.0, [1.0])
    buf.push(0.1, [2.0])
    buf.push(0.1, [3.0])
    assert len(buf) == 2 and buf.sample(0.1)[0] == 3.0
    with pytest.raises(ValueError):
        buf.push(0.05, [0.0])
    with pytest.raises(DelayBufferError):
        DelayBuffer(4, 1).sample(0.0)
