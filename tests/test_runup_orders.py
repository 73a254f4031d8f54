"""Order tracking of run-ups and run-downs (rigpipe.signal.orders) against truths computed
independently: order tones of known amplitude on a speed ramp, and a single-degree-of-freedom
oscillator driven by an order force on a ramp (integrated by scipy's exact zero-order-hold
discretisation), whose resonance and damping follow from its closed-form FRF."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal as sps

from rigpipe.errors import InputError
from rigpipe.signal import orders as od


def ramp(n0, n1, duration, fs):
    """Time grid, pinion angle (rad) and speed (rpm) of a linear speed ramp n0 -> n1 (rpm)."""
    t = np.arange(int(duration * fs)) / fs
    r = (n1 - n0) / duration
    theta = 2 * np.pi * (n0 * t + 0.5 * r * t * t) / 60.0
    return t, theta, n0 + r * t


@pytest.mark.parametrize("n0,n1,dur", [(317.0, 1893.0, 6.3), (2210.0, 405.0, 4.7)])
def test_order_amplitudes_of_a_known_ramp(n0, n1, dur):
    """Tones at a mesh order (z = 23), its 2nd harmonic, shaft order 1 and the gear's order 23/37
    (not on a DFT bin), with amplitudes linear in speed: each window's order amplitude equals
    the truth averaged over the window. Tolerance 0.3 % plus the Hann leakage of the other tones: the amplitude changes linearly across
    a window, so the Hann-weighted mean equals the centre value to second order; the cubic
    interpolation error at >= 20 samples per period is < 2.5e-4 (resample.sample_at)."""
    fs = 20000.0
    t, th, n = ramp(n0, n1, dur, fs)
    truth = {"mesh1": (23.0, lambda s: 1e-6 * (0.5 + s / 1000.0)),
             "mesh2": (46.0, lambda s: 0.3e-6 * (2.5 - s / 1000.0)),
             "pinion1": (1.0, lambda s: 2e-6 + 0 * s),
             "gear1": (23 / 37, lambda s: 0.7e-6 * (1 + s / 2000.0))}
    x = sum(f(n) * np.cos(o * th + 0.3 * o) for o, f in truth.values())
    os_ = od.OrderSet.for_pair((23, 37), mesh_orders=2, shaft_orders=1)
    assert os_.orders["gear1"] == pytest.approx(23 / 37)
    tr = od.track(t, th, {"te_m": x}, os_, rate_hz=fs, revolutions=10, overlap=0.5)
    assert len(tr.windows) >= 15
    direction = np.sign(n1 - n0)
    assert np.all(np.sign(np.diff(tr.windows["speed_rpm"])) == direction)
    # truth per window: the Hann-weighted mean over the window's angle of A(n(θ)), with the
    # ramp's closed-form n(θ) = sqrt(n0² + 2·r·60·θ/2π) (θ from the window's start time)
    w = tr.windows
    r = (n1 - n0) / dur
    for label, (o, f) in truth.items():
        g = tr.cuts[(tr.cuts["signal"] == "te_m") & (tr.cuts["order_label"] == label)].sort_values("window")
        want = []
        for ts_, te_ in zip(g["t_start_s"], g["t_end_s"]):
            rev = (n0 * np.array([ts_, te_]) + 0.5 * r * np.array([ts_, te_]) ** 2) / 60.0
            u = np.linspace(0, 1, 4001)[:-1]
            nn = np.sqrt(n0 * n0 + 2 * r * 60 * (rev[0] + u * (rev[1] - rev[0])))
            hw = 0.5 - 0.5 * np.cos(2 * np.pi * u)
            want.append(np.sum(hw * f(nn)) / np.sum(hw))
        # plus the Hann leakage of the other tones: |W(δ)| = |sinc δ / (1 − δ²)| at δ = R·Δo bins
        # (Harris 1978), relative to this tone (gear1 sits 3.8 bins from the 2.9x larger pinion1)
        leak = sum(abs(np.sinc(10 * (o2 - o)) / (1 - (10 * (o2 - o)) ** 2)) * float(np.max(f2(np.asarray([n0, n1]))))
                   for o2, f2 in truth.values() if o2 != o) / float(np.min(f(np.asarray([n0, n1]))))
        np.testing.assert_allclose(g["amplitude"], want, rtol=3e-3 + leak, err_msg=label)
    # the window's mean speed: R revolutions over the closed-form time they take
    ts_, te_ = w["t_start_s"].to_numpy(), w["t_end_s"].to_numpy()
    revs = ((n0 * te_ + 0.5 * r * te_ ** 2) - (n0 * ts_ + 0.5 * r * ts_ ** 2)) / 60.0
    np.testing.assert_allclose(revs, 10.0, rtol=1e-4)
    np.testing.assert_allclose(w["speed_rpm"], 60 * 10.0 / (te_ - ts_), rtol=1e-6)
    sm = od.sweep_summary(w, os_, 10)
    assert sm["direction"] == ("up" if n1 > n0 else "down")
    assert sm["sweep_rate_rpm_s"] == pytest.approx((n1 - n0) / dur, rel=0.02)


def sdof_runup(fn, zeta, order, n0, n1, dur, fs, F0=1.0, m=1.0):
    """Displacement of m x'' + c x' + k x = F0 cos(order·θ(t)) on a speed ramp (exact ZOH)."""
    t, th, n = ramp(n0, n1, dur, fs)
    wn = 2 * np.pi * fn
    k, c = m * wn * wn, 2 * zeta * m * wn
    sysd = sps.cont2discrete(([1.0], [m, c, k]), 1.0 / fs, method="zoh")
    x = sps.lfilter(np.ravel(sysd[0]), np.ravel(sysd[1]), F0 * np.cos(order * th))
    return t, th, n, x, k


def half_power_truth(fn, zeta, k):
    """Peak, peak frequency and the half-power damping estimate of the closed-form receptance
    |H| = 1/(k·sqrt((1−r²)² + (2ζr)²)) on a fine frequency grid."""
    f = np.linspace(0.5 * fn, 1.5 * fn, 200001)
    r = f / fn
    H = 1.0 / (k * np.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2))
    i = int(np.argmax(H))
    above = f[H >= H[i] / math.sqrt(2)]
    return H[i], f[i], (above[-1] - above[0]) / (2 * f[i])


@pytest.mark.parametrize("n0,n1,dur", [(310.0, 1270.0, 48.0), (1330.0, 290.0, 41.0)])
def test_sdof_resonance_and_damping(n0, n1, dur):
    """A chirp-driven SDOF (f_n = 137.3 Hz, ζ = 0.021) excited at order 11: the order cut's
    resonance lies at the speed where 11·n/60 = f_n within a tenth of its −3 dB band, its amplitude
    within 3 % of the closed-form FRF peak and its half-power damping within 5 % of the FRF's
    (measured: 0.6 % low and 0.9–1.7 % high, 2.1–2.7 rpm late). The sweep
    (about 21–25 rpm/s, 3.9–4.6 Hz/s at the order) is slow: T_hp/τ ≈ 23–27 build-up times in the
    band; the residual bias is the sweep's (peak lowered, moved in the sweep direction by a few
    tenths of a hertz) and the window's averaging over its 2 revolutions."""
    fn, zeta, order, fs = 137.3, 0.021, 11.0, 8000.0
    t, th, n, x, k = sdof_runup(fn, zeta, order, n0, n1, dur, fs)
    os_ = od.OrderSet({"mesh1": order})
    tr = od.track(t, th, {"x": x}, os_, rate_hz=fs, revolutions=2, overlap=0.5, spectrum=False)
    s, a, o = tr.cut("x", "mesh1")
    peaks = od.resonances(s, a, o, sweep_rate_rpm_s=(n1 - n0) / dur)
    assert peaks, "no resonance found"
    p = peaks[0]
    Hmax, fpk, z_hp = half_power_truth(fn, zeta, k)
    # located within a tenth of its own −3 dB band in speed (2ζ·n_r), late in the sweep direction:
    # the response lags the excitation by about its build-up time (the sweep's bias)
    n_r = 60 * fpk / order
    shift = p["speed_rpm"] - n_r
    assert abs(shift) <= 0.1 * 2 * zeta * n_r
    assert np.sign(shift) == np.sign(n1 - n0)
    assert p["frequency_hz"] == pytest.approx(fpk, rel=0.01)
    assert p["amplitude"] == pytest.approx(Hmax, rel=0.03)
    assert p["damping_ratio"] == pytest.approx(z_hp, rel=0.05)
    assert p["amplification"] > 10
    assert p["dwell_ratio"] > od.MIN_DWELL_RATIO and not any("too fast" in nt for nt in p["notes"])
    # off resonance the cut follows the FRF (quasi-stationary): within 2 % below 0.7 f_n
    r = o * s / 60.0 / fn
    H = 1.0 / (k * np.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2))
    sel = r < 0.7
    np.testing.assert_allclose(a[sel], H[sel], rtol=0.02)


def test_fast_sweep_is_flagged_with_numbers():
    """The same oscillator swept 12x faster: the dwell ratio drops below the limit and the note
    says so with the rate; with 16-revolution windows the speed change per window smears the
    order over several bins and the sweep summary says so too."""
    fn, zeta, order, fs = 137.3, 0.021, 11.0, 8000.0
    t, th, n, x, k = sdof_runup(fn, zeta, order, 310.0, 1270.0, 4.0, fs)
    os_ = od.OrderSet({"mesh1": order})
    tr = od.track(t, th, {"x": x}, os_, rate_hz=fs, revolutions=2, overlap=0.5, spectrum=False)
    s, a, o = tr.cut("x", "mesh1")
    p = od.resonances(s, a, o, sweep_rate_rpm_s=240.0)[0]
    assert p["dwell_ratio"] < od.MIN_DWELL_RATIO
    assert any("sweep too fast" in nt and "Hz/s" in nt for nt in p["notes"])
    tr16 = od.track(t, th, {"x": x}, os_, rate_hz=fs, revolutions=16, overlap=0.5, spectrum=False)
    sm = od.sweep_summary(tr16.windows, os_, 16)
    assert sm["smear_bins"] > 1 and "rpm within one 16-revolution window" in sm["notes"][0]


def test_windows_do_not_span_a_gap_and_errors_are_one_line():
    fs = 5000.0
    t, th, n = ramp(600.0, 900.0, 3.0, fs)
    x = np.cos(23 * th)
    cut = t.size // 2
    segs = [(0, cut - 100), (cut + 100, t.size)]
    plan = od.plan_windows(th, revolutions=4, overlap=0.0, segments=segs)
    for i0, i1, _ in plan:
        assert (i1 <= segs[0][1]) or (i0 >= segs[1][0])
    with pytest.raises(InputError, match="one analysis window needs 400 whole revolutions"):
        od.track(t, th, {"x": x}, od.OrderSet({"m": 23.0}), rate_hz=fs, revolutions=400)
    with pytest.raises(InputError, match="overlap"):
        od.plan_windows(th, overlap=1.0)


@pytest.mark.parametrize("n0,n1,dur", [(400.0, 1300.0, 2.0), (1300.0, 350.0, 2.5), (791.0, 791.0, 2.0)])
def test_graduation_estimate_on_a_ramp(n0, n1, dur):
    """The encoder line-error estimate (synchronous average of edge times) on a run-up, a run-down
    and a steady speed: edges of a 4000-line encoder with a known once- and twice-per-revolution
    line error (3 arcsec) on a constant-acceleration shaft (closed-form edge times, 40 MHz
    counter). The estimate matches the truth (orders 1 and the mesh orders excluded, as the
    estimate does) within 0.5 arcsec RMS (measured: 0.02 steady, 0.24–0.38 on the ramps, whose
    speed changes by 3x in 2 s) and a 0.3 arcsec 7th order within 0.1 arcsec (0.24 found on the
    fastest ramp). Before the curvature and drift corrections the ramps gave 36–37 arcsec RMS of
    false error (201 arcsec peak to peak at 18000 lines)."""
    from rigpipe.signal import encoder as enc

    N = 4000
    a = (n1 - n0) / 60 * 2 * np.pi / dur
    w0 = n0 / 60 * 2 * np.pi
    k = np.arange(1, int((w0 * dur + 0.5 * a * dur * dur) / (2 * np.pi) * N))
    u = 2 * np.pi * np.arange(N) / N
    g = 3 / 206265 * (np.sin(u + 0.4) + 0.4 * np.sin(2 * u + 1.0)) + 0.3 / 206265 * np.sin(7 * u)
    phi = k * 2 * np.pi / N + g[k % N]
    t = (-w0 + np.sqrt(w0 * w0 + 2 * a * phi)) / a if abs(a) > 1e-9 else phi / w0
    t = np.floor(t * 40e6) / 40e6
    est = enc.estimate_graduation_error(t, k, N, exclude_orders=enc.mesh_exclusion_orders(47, N))
    E = np.fft.rfft(g - g.mean())
    E[0] = 0
    E[est.excluded_orders] = 0
    truth = np.fft.irfft(E, n=N)
    err = (est.error_rad - truth) * 206265
    assert np.std(err) < 0.5
    # the 7th order (0.3 arcsec, not excluded) is found
    assert abs(np.fft.rfft(est.error_rad)[7]) * 2 / N * 206265 == pytest.approx(0.3, abs=0.1)
