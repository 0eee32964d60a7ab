"""Force-history figures (engine/forces.py) against closed forms."""

import math

import numpy as np
import pytest

from engine.forces import centred_running_mean, force_figures, running_mean, running_mean_peak


def test_running_mean_of_a_sine_over_half_its_period_peaks_at_two_over_pi():
    # max over s of (2/T) integral_s^{s+T/2} sin(2 pi t/T) dt = 2/pi, at s = 0
    period = 0.4
    t = np.linspace(0.0, 2.0, 20001)
    assert running_mean_peak(t, np.sin(2 * math.pi * t / period), period / 2) == pytest.approx(
        2 / math.pi, rel=1e-6
    )


def test_running_mean_on_uneven_samples_is_exact_for_a_linear_force():
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 400)]))
    times, means = running_mean(t, 5.0 + 2.0 * t, 0.25)
    # the trailing mean of a + b t over [t - w, t] is a + b (t - w/2); trapezoids are exact
    np.testing.assert_allclose(means, 5.0 + 2.0 * (times - 0.125), rtol=1e-12)
    assert times[0] >= 0.25 - 1e-12


def test_a_one_step_spike_is_weighed_by_its_duration():
    dt, window = 1e-3, 0.1
    t = np.arange(0.0, 1.0 + dt / 2, dt)
    f = np.full(t.size, 100.0)
    f[600] = 5000.0  # one sample: the impact spike of a projection step
    figures = force_figures(t, f, window=window)
    assert figures.peak == 5000.0 and figures.peak_time == pytest.approx(0.6)
    # the spike's triangle has area 4900 dt over the window
    assert figures.smoothed_peak == pytest.approx(100.0 + 4900.0 * dt / window, rel=1e-9)


def test_impact_mean_starts_at_the_threshold():
    t = np.linspace(0.0, 2.0, 2001)
    f = np.where(t >= 1.0, 300.0, 0.5)
    figures = force_figures(t, f, threshold=1.0)
    assert figures.impact_time == pytest.approx(1.0)
    assert figures.impact_mean == pytest.approx(300.0)


def test_the_impact_mean_stops_at_a_release_and_so_does_not_follow_the_run_length():
    """A bearing-held body: 300 N/m from the impact at 1 s, released at 1.5 s, after which
    it is carried along and the force falls to 20. Bounded by the release the mean is the
    load the bearings carried, whatever the run's length; unbounded it follows t_end."""
    t = np.linspace(0.0, 4.0, 4001)
    f = np.where(t >= 1.0, np.where(t > 1.5, 20.0, 300.0), 0.5)
    for t_end in (2.0, 4.0):
        kept = t <= t_end
        bounded = force_figures(t[kept], f[kept], threshold=1.0, until=1.5)
        assert bounded.impact_time == pytest.approx(1.0) and bounded.impact_end == pytest.approx(1.5)
        assert bounded.impact_mean == pytest.approx(300.0, rel=2e-3)
    open_ended = [force_figures(t[t <= e], f[t <= e], threshold=1.0).impact_mean for e in (2.0, 4.0)]
    assert open_ended[0] == pytest.approx((300 * 0.5 + 20 * 0.5) / 1.0, rel=3e-3)
    assert open_ended[1] == pytest.approx((300 * 0.5 + 20 * 2.5) / 3.0, rel=3e-3)
    # a release before the impact leaves no impact to average
    assert math.isnan(force_figures(t, f, threshold=1.0, until=0.5).impact_mean)


def test_short_or_empty_histories():
    assert math.isnan(force_figures(np.array([]), np.array([])).peak)
    one = force_figures(np.array([0.0]), np.array([7.0]))
    assert one.peak == 7.0 and math.isnan(one.smoothed_peak) and math.isnan(one.impact_mean)
    short = np.linspace(0.0, 0.05, 11)
    assert running_mean_peak(short, np.full(11, 4.0), 0.1) == pytest.approx(4.0)
    nan_rows = force_figures(np.array([0.0, 0.1, 0.2]), np.array([1.0, np.nan, 3.0]))
    assert nan_rows.peak == 3.0


def test_the_centred_mean_of_a_linear_force_is_the_force_itself():
    t = np.linspace(0.0, 1.0, 501)
    times, means = centred_running_mean(t, 5.0 + 2.0 * t, 0.2)
    np.testing.assert_allclose(means, 5.0 + 2.0 * times, rtol=1e-12)
    assert times[0] == pytest.approx(0.1) and times[-1] == pytest.approx(0.9)


def test_round_off_on_a_dry_body_is_no_impact():
    """A body the water never reaches carries round-off (1e-13 N/m): 5% of its largest
    value made an "impact" of 0 kN/m; below a thousandth of the body's weight none starts."""

    from engine.body_figures import _impact_threshold

    t = np.linspace(0.0, 1.0, 201)
    noise = 1e-13 * np.sin(37.0 * t)
    figures = force_figures(t, noise, threshold=_impact_threshold(noise, 22500.0, 9.81))
    assert math.isnan(figures.impact_time) and math.isnan(figures.impact_mean)
    wet = np.where(t > 0.5, 2e5, noise)  # a real load is found as before
    figures = force_figures(t, wet, threshold=_impact_threshold(wet, 22500.0, 9.81))
    assert figures.impact_time == pytest.approx(t[t > 0.5][0]) and figures.impact_mean == pytest.approx(2e5)
