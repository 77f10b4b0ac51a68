"""The stop rules on synthetic curves: a rising curve runs on, a flat one stops, never before min_episodes."""
import numpy as np
import pytest

from pb_pursuit.training.stopping import converged, plateaued, schedule_converged, window_means


def test_window_means_are_the_running_means():
    np.testing.assert_allclose(window_means([1, 2, 3, 4], 2), [1.5, 2.5, 3.5])
    assert window_means([1, 2], 3).size == 0


def test_a_rising_curve_has_not_plateaued_a_flat_noisy_one_has():
    rng = np.random.default_rng(0)
    rising = np.linspace(-5000, 1000, 6000) + rng.normal(0, 300, 6000)
    flat = np.full(6000, -2000.0) + rng.normal(0, 300, 6000)
    assert not plateaued(rising, window=1000, min_episodes=2000, min_delta=50)
    assert plateaued(flat, window=1000, min_episodes=2000, min_delta=50)


def test_a_curve_that_rose_then_flattened_stops_within_two_windows():
    curve = np.concatenate([np.linspace(-5000, 0, 3000), np.zeros(3000)])
    stops = [n for n in range(2000, 6001, 100) if plateaued(curve[:n], 1000, 2000, 50)]
    # the window means keep rising until a whole window lies on the flat part (episode 4000); the gain over the
    # last window falls below min_delta some hundred episodes later
    assert stops and 4000 < stops[0] <= 5000


def test_never_before_min_episodes_or_two_windows():
    flat = np.zeros(5000)
    assert not plateaued(flat[:2999], window=1000, min_episodes=3000, min_delta=50)
    assert plateaued(flat[:3000], window=1000, min_episodes=3000, min_delta=50)
    assert not plateaued(flat[:1999], window=1000, min_episodes=10, min_delta=50)


@pytest.mark.parametrize("sr_r, sr_c, eta, met", [(0.5, 0.5, 0.1, True), (0.55, 0.45, 0.1, True),
                                                   (0.56, 0.44, 0.1, False), (0.9, 0.1, 0.1, False)])
def test_the_eta_criterion(sr_r, sr_c, eta, met):
    assert converged(sr_r, sr_c, eta) is met


def test_the_eta_criterion_counts_from_min_phases_on():
    assert not schedule_converged(1, 0.5, 0.5, 0.1, min_phases=2)  # S1 meets S0's runner: no equilibrium yet
    assert schedule_converged(2, 0.5, 0.5, 0.1, min_phases=2) and schedule_converged(1, 0.5, 0.5, 0.1, 1)
    assert not schedule_converged(3, 0.7, 0.3, 0.1, min_phases=2)
