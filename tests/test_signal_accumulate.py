"""Accumulators of rigpipe.signal.accumulate against the whole-array functions of rigpipe.signal.

Truth: the existing whole-record functions (metrics.summary, spectra.amplitude_spectrum / psd /
tsa / order_spectrum, metrics.speed_binned_rms) on the concatenation, and for the trend row a
synthetic sine of known amplitude. Data is split into random uneven blocks (seeded), with gaps
(segments) and blocks given out of order and spread over several accumulators that are merged.

Tolerances (pytest.approx always with abs=0 or an explicit scale: its default abs=1e-12 would
swallow every µm-sized value): the accumulators compute the same quantities with another float64 summation order
(block sums, then combined), so they agree to ~1e-15 relative; 1e-12 relative leaves three
orders of margin for records of ~10⁵–10⁶ samples (summation error grows ~√N·ε).
"""
import math

import numpy as np
import pytest

from rigpipe.errors import InputError
from rigpipe.signal import accumulate as acc
from rigpipe.signal import metrics as met
from rigpipe.signal import noise, resample, spectra

RTOL = 1e-12      # float64 summation order (module docstring)
FS = 20_000.0     # Hz, a derived grid rate of the seed 003 chain
MESH = 617.3      # Hz, a mesh frequency nobody tuned to


def _signal(n, seed=3, fs=FS, mean=4.3e-5):
    """Derived-signal-like record: a static value, three mesh harmonics with a shaft-order
    sideband, white noise and a few spikes (heavy tail for the kurtosis)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    x = mean + 1.37e-6 * np.sin(2 * np.pi * MESH * t + 0.3)
    x += 0.41e-6 * np.sin(2 * np.pi * 2 * MESH * t + 1.1) + 0.13e-6 * np.sin(2 * np.pi * (MESH + 13.1) * t)
    x += 0.2e-6 * rng.standard_normal(n)
    x[rng.integers(0, n, 5)] += 3e-6
    return x


def _cuts(n, rng, k):
    """k − 1 random uneven cut points in (0, n), sorted, unique."""
    return np.unique(rng.integers(1, n, size=k - 1))


def _blocks(lo, hi, rng, k, overlap):
    """Random uneven blocks of [lo, hi): (start, stop, own) where the owned ranges partition
    [lo, hi) and each block extends ``overlap`` samples past what it owns."""
    edges = np.concatenate(([lo], lo + _cuts(hi - lo, rng, k), [hi]))
    return [(int(a), int(min(b + overlap, hi)), (int(a), int(b))) for a, b in zip(edges[:-1], edges[1:])]


# --------------------------------------------------------------------------- moments
def test_moments_equal_summary_of_concatenation():
    rng = np.random.default_rng(11)
    x = _signal(200_003)
    truth = met.summary(x)
    cuts = np.concatenate(([0], _cuts(x.size, rng, 37), [x.size]))
    parts = [acc.Moments() for _ in range(3)]
    order = rng.permutation(cuts.size - 1)                 # blocks out of order, on three workers
    for j, i in enumerate(order):
        parts[j % 3].add(x[cuts[i]:cuts[i + 1]], start=int(cuts[i]))
    m = parts[0].merge(parts[1]).merge(parts[2]).result()
    for key in ("mean", "rms", "std", "peak_to_peak", "kurtosis", "crest_factor"):
        assert m[key] == pytest.approx(truth[key], rel=RTOL, abs=0), key
    assert m["n"] == truth["n"]


def test_moments_single_samples_and_offset_mean():
    """Blocks of one sample (the worst case of the combination) and a mean 10⁴ × the fluctuation."""
    rng = np.random.default_rng(5)
    x = 1.0 + 1e-4 * rng.standard_normal(4001)
    m = acc.Moments()
    for v in x:
        m.add(np.array([v]))
    truth = met.summary(x)
    # the fluctuation is 1e-4 of the value: the whole-array two-pass mean itself carries ~ε/1e-4
    for key in ("mean", "rms", "kurtosis", "crest_factor"):
        assert m.result()[key] == pytest.approx(truth[key], rel=1e-9, abs=0), key


def test_moments_bad_input_names_the_position():
    m = acc.Moments(name="te_m")
    m.add(np.ones(10), start=0)
    bad = np.ones(10)
    bad[7] = np.nan
    with pytest.raises(InputError, match=r"te_m: 1 non-finite value\(s\) in the block at sample 10 \(the first at sample 17\)"):
        m.add(bad, start=10)
    with pytest.raises(InputError, match="empty signal"):
        acc.Moments(name="x").result()


# --------------------------------------------------------------------------- Welch
@pytest.mark.parametrize("kind", ["amplitude", "psd"])
def test_welch_equals_whole_record_with_gaps(kind):
    rng = np.random.default_rng(23 if kind == "psd" else 29)
    x = _signal(150_011)
    segs = [(0, 61_007), (61_007, 61_900), (61_900, 150_011)]     # the middle one too short for a window
    res = 7.3
    if kind == "amplitude":
        f0, truth = spectra.amplitude_spectrum(x, FS, res, segments=segs)
        make = lambda: acc.AmplitudeSpectrum(FS, res, segments=segs)      # noqa: E731
    else:
        f0, truth = spectra.psd(x, FS, res, segments=segs)
        make = lambda: acc.PSD(FS, res, segments=segs)                    # noqa: E731
    workers = [make() for _ in range(3)]
    need = workers[0].needs_overlap_samples
    blocks = _blocks(0, x.size, rng, 23, need)
    for j, i in enumerate(rng.permutation(len(blocks))):
        a, b, own = blocks[i]
        workers[j % 3].add(x[a:b], a, own=own)
    w = workers[0].merge(workers[1]).merge(workers[2])
    f, p = w.result()
    np.testing.assert_array_equal(f, f0)
    np.testing.assert_allclose(p, truth, rtol=RTOL, atol=0)


def test_welch_sequential_blocks_without_ownership():
    """One accumulator, overlapping blocks in order, own=None: each window counted once."""
    rng = np.random.default_rng(31)
    x = _signal(90_001)
    f0, truth = spectra.psd(x, FS, 10.0)
    w = acc.PSD(FS, 10.0)
    for a, b, _ in _blocks(0, x.size, rng, 17, w.needs_overlap_samples + 57):
        w.add(x[a:b], a)
    np.testing.assert_allclose(w.result()[1], truth, rtol=RTOL, atol=0)


def test_welch_missing_overlap_is_detected():
    x = _signal(60_000)
    w = acc.PSD(FS, 10.0)
    w.add(x[:30_000], 0)
    w.add(x[30_000:], 30_000)            # no overlap: the windows across 30 000 are never seen
    with pytest.raises(ValueError, match="not counted"):
        w.result()


def test_welch_double_count_on_merge_is_refused():
    x = _signal(60_000)
    a, b = acc.PSD(FS, 10.0), acc.PSD(FS, 10.0)
    a.add(x, 0)
    b.add(x[:40_000], 0)
    with pytest.raises(ValueError, match="counted twice"):
        a.merge(b)


def test_welch_median_exact_and_bounded():
    rng = np.random.default_rng(41)
    x = _signal(120_000)
    segs = [(0, 50_000), (50_000, 120_000)]
    f0, truth = spectra.psd(x, FS, 10.0, average="median", segments=segs)
    w = acc.PSD(FS, 10.0, average="median", segments=segs)
    for a, b, own in _blocks(0, x.size, rng, 9, w.needs_overlap_samples):
        w.add(x[a:b], a, own=own)
    np.testing.assert_allclose(w.result()[1], truth, rtol=RTOL, atol=0)
    small = acc.PSD(FS, 10.0, average="median", max_median_bytes=1e5)
    with pytest.raises(InputError, match="use mean averaging"):
        small.add(x, 0)


def test_welch_too_short_is_the_whole_record_error():
    x = _signal(1000)
    w = acc.PSD(FS, 1.0)
    w.add(x, 0)
    with pytest.raises(InputError, match="too short for a 1 Hz resolution"):
        w.result()
    with pytest.raises(InputError, match="too short"):
        spectra.psd(x, FS, 1.0)


def test_harmonics_and_noise_floor_from_accumulated_spectra():
    rng = np.random.default_rng(43)
    x = _signal(200_000)
    res = 5.1
    amp, p, mom = acc.AmplitudeSpectrum(FS, res), acc.PSD(FS, res), acc.Moments()
    need = max(amp.needs_overlap_samples, p.needs_overlap_samples)
    for a, b, own in _blocks(0, x.size, rng, 13, need):
        amp.add(x[a:b], a, own=own)
        p.add(x[a:b], a, own=own)
        mom.add(x[own[0]:own[1]], own[0])
    f, A = spectra.amplitude_spectrum(x, FS, res)
    truth = spectra.mesh_harmonics(f, A, MESH, 3, shaft_hz={"pinion": 13.1}, max_hz=3000.0)
    got = acc.mesh_harmonics(amp, MESH, 3, shaft_hz={"pinion": 13.1}, max_hz=3000.0)
    assert [r["harmonic"] for r in got] == [r["harmonic"] for r in truth]
    for g, t in zip(got, truth):
        assert g["amplitude"] == pytest.approx(t["amplitude"], rel=RTOL, abs=0)
        assert g["f_found"] == pytest.approx(t["f_found"], rel=RTOL, abs=0)
    # independent check of the plumbing: the 1.37 µm line is read as 1.37 µm (flat-top, < 0.1 %)
    assert got[0]["amplitude"] == pytest.approx(1.37e-6, rel=2e-3, abs=0)
    fp, P = spectra.psd(x, FS, res)
    emp = noise.empirical_floor(fp, P, MESH, 2000.0, shaft_hz={"pinion": 13.1})
    nf = acc.noise_floor(p, mom, MESH, 2000.0, shaft_hz={"pinion": 13.1})
    assert nf["empirical"] == pytest.approx(emp, rel=RTOL, abs=0)
    assert nf["snr_db"] == pytest.approx(noise.snr_db(met.summary(x)["rms"], emp), rel=RTOL, abs=0)


# --------------------------------------------------------------------------- TSA and order spectrum
SHAFT = 13.1                                  # Hz, pinion
SPR = int(2 * round(FS / SHAFT / 2))          # samples per revolution as derive chooses them


def _shaft_record(n=60_000, gap_at=21_000, seed=7):
    """Signal and pinion angle on the grid, with a gap at ``gap_at`` (the time and the angle jump,
    as the concatenated derived record of two segments does), a large absolute angle (long run)
    and a ±0.4 % speed fluctuation."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    t[gap_at:] += 0.7317
    theta = 2 * np.pi * SHAFT * t + 0.004 * np.sin(2 * np.pi * 1.3 * t) * 2 * np.pi + 98_765.4321
    x = 1e-6 * (np.sin(3 * theta) + 0.3 * np.sin(47 * theta + 0.2)) + 0.3e-6 * rng.standard_normal(n)
    return x, theta, [(0, gap_at), (gap_at, n)]


def _whole_angle_domain(x, theta, segs):
    """The angle-domain record as rigpipe.derive builds it (per segment, whole revolutions)."""
    parts = []
    for a, b in segs:
        _, pos = resample.angle_positions(theta[a:b], SPR)
        parts.append(resample.sample_at(x[a:b], pos))
    return parts


def test_tsa_equals_whole_record_over_gaps_and_workers():
    rng = np.random.default_rng(13)
    x, theta, segs = _shaft_record()
    truth, R = spectra.tsa(np.concatenate(_whole_angle_domain(x, theta, segs)), SPR)
    workers = [acc.TSA(SPR, segs) for _ in range(2)]
    blocks = _blocks(0, x.size, rng, 15, int(SPR * 1.02) + 8)
    for j, i in enumerate(rng.permutation(len(blocks))):
        a, b, own = blocks[i]
        workers[j % 2].add(x[a:b], theta[a:b], a, own=own)
    av, R2 = workers[0].merge(workers[1]).result()
    assert R2 == R
    # summation order only (R ≈ 40 revolutions); relative to the signal's amplitude
    np.testing.assert_allclose(av, truth, rtol=0, atol=RTOL * np.max(np.abs(x)))


def test_tsa_sequential_blocks_and_missing_overlap():
    rng = np.random.default_rng(17)
    x, theta, segs = _shaft_record()
    truth, R = spectra.tsa(np.concatenate(_whole_angle_domain(x, theta, segs)), SPR)
    t = acc.TSA(SPR, segs)
    for a, b, _ in _blocks(0, x.size, rng, 9, 2 * SPR):
        t.add(x[a:b], theta[a:b], a)
    np.testing.assert_allclose(t.result()[0], truth, rtol=0, atol=RTOL * np.max(np.abs(x)))
    short = acc.TSA(SPR, segs)
    for a, b, own in _blocks(0, x.size, rng, 9, 0):          # no overlap: revolutions across cuts lost
        short.add(x[a:b], theta[a:b], a, own=own)
    with pytest.raises(ValueError, match="not counted"):
        short.result()
    with pytest.raises(InputError, match="every segment's length"):
        acc.TSA(SPR, None)


def test_tsa_block_ends_on_a_stencil():
    """Blocks that end one sample short of a revolution's last interpolation stencil, and then
    exactly on it: the short block must leave the revolution to the next one (no clipped stencil)."""
    x, theta, segs = _shaft_record()
    truth, R = spectra.tsa(np.concatenate(_whole_angle_domain(x, theta, segs)), SPR)
    _, pos = resample.angle_positions(theta[:segs[0][1]], SPR)
    last = np.floor(pos.reshape(-1, SPR)[:, -1]).astype(int) + 2        # the last sample each revolution uses
    for short in (0, 1):
        t = acc.TSA(SPR, segs)
        a = 0
        for r in (2, 5, 9):
            e = last[r] + 1 - short
            t.add(x[a:e], theta[a:e], a)
            a = e - 2 * SPR
        t.add(x[a:], theta[a:], a)
        np.testing.assert_allclose(t.result()[0], truth, rtol=0, atol=RTOL * np.max(np.abs(x)))
    # a block starting ON revolution 4's first position lacks the sample before it (its stencil):
    # it must leave revolution 4 to the block that starts earlier (and also holds revolution 3), added after it
    first = np.floor(pos.reshape(-1, SPR)[:, 0]).astype(int)
    t = acc.TSA(SPR, segs)
    t.add(x[:first[4]], theta[:first[4]], 0)
    t.add(x[first[4]:], theta[first[4]:], first[4])
    t.add(x[first[3] - 3:first[6]], theta[first[3] - 3:first[6]], first[3] - 3)
    np.testing.assert_allclose(t.result()[0], truth, rtol=0, atol=RTOL * np.max(np.abs(x)))


def test_order_spectrum_equals_whole_record():
    rng = np.random.default_rng(19)
    x, theta, segs = _shaft_record()
    parts = _whole_angle_domain(x, theta, segs)
    bounds = np.cumsum([0] + [p.size for p in parts])
    o0, truth = spectra.order_spectrum(np.concatenate(parts), SPR, 0.25,
                                       segments=list(zip(bounds[:-1], bounds[1:])))
    probe = acc.OrderSpectrum(SPR, 0.25, segs)
    need = int((probe.needs_overlap_revolutions + 0.05) * SPR * 1.01) + 8
    blocks = _blocks(0, x.size, rng, 11, need)
    workers = [acc.OrderSpectrum(SPR, 0.25, segs) for _ in range(2)]
    for j, (a, b, own) in enumerate(blocks):            # in order, each block told its segment's start angle
        seg = next(s for s in segs if s[0] <= a < s[1])
        workers[j % 2].add(x[a:b], theta[a:b], a, own=own, first_angle=theta[seg[0]])
    o, amp = workers[0].merge(workers[1]).result()
    np.testing.assert_array_equal(o, o0)
    np.testing.assert_allclose(amp, truth, rtol=RTOL, atol=0)
    # independent: the 47th-order line of 0.3 µm (flat-top, < 0.1 % scalloping + noise)
    assert amp[np.argmin(np.abs(o - 47))] == pytest.approx(0.3e-6, rel=0.02, abs=0)


# --------------------------------------------------------------------------- speed bins
def test_speed_binned_rms_equals_whole_record():
    rng = np.random.default_rng(37)
    n = 100_001
    speed = 900 + 250 * np.linspace(0, 1, n) ** 1.7 + rng.normal(0, 3, n)     # a run-up
    x = _signal(n) * (speed / 1000) ** 2
    truth = met.speed_binned_rms(x, speed, 10)
    first = acc.Moments()
    for s in np.array_split(speed, 7):
        first.add(s)                                               # first pass: the speed range
    edges = acc.speed_bin_edges(10, first.min, first.max)
    b = [acc.SpeedBinnedRMS(edges) for _ in range(2)]
    cuts = np.concatenate(([0], _cuts(n, rng, 19), [n]))
    for j in range(cuts.size - 1):
        b[j % 2].add(x[cuts[j]:cuts[j + 1]], speed[cuts[j]:cuts[j + 1]])
    got = b[0].merge(b[1]).result()
    np.testing.assert_array_equal(got["count"], truth["count"])
    np.testing.assert_allclose(got["speed_lo"], truth["speed_lo"], rtol=RTOL)
    np.testing.assert_allclose(got["mean"], truth["mean"], rtol=RTOL)
    np.testing.assert_allclose(got["rms"], truth["rms"], rtol=RTOL)


# --------------------------------------------------------------------------- trends
def test_trend_row_recovers_an_untuned_sine_off_bin():
    """617.3 Hz at 1.37 µm (+ 2nd harmonic 0.41 µm, a sideband, a static value, noise) over an
    interval of 0.0731 s: 45.1 periods, not a whole number of DFT bins; times since an epoch origin."""
    fs = 25_600.0
    origin_s = 1.7e9 % 86_400                                     # a time of day, as a device clock gives
    t = origin_s + np.arange(int(0.0731 * fs)) / fs
    rng = np.random.default_rng(53)
    ph = 2 * np.pi * MESH * t
    x = 4.3e-5 + 1.37e-6 * np.sin(ph + 0.9) + 0.41e-6 * np.cos(2 * ph - 0.4)
    x = x + 0.05e-6 * np.sin(2 * np.pi * (MESH + 13.1 * 5) * t) + 1e-9 * rng.standard_normal(t.size)
    speeds = {"pinion_speed_rpm": np.full(t.size, MESH * 60 / 47)}
    row = acc.trend_row(t, {"te_m": x}, harmonics=3, mesh_hz=MESH, speeds=speeds, scalar_means={"torque": 512.5})
    assert row["te_m_h1"] == pytest.approx(1.37e-6, rel=2e-4, abs=0)     # the sideband's Hann leakage (Δ ≈ 4.8 bins)
    assert row["te_m_h2"] == pytest.approx(0.41e-6, rel=2e-3, abs=0)
    assert row["te_m_h3"] < 2e-9
    truth_rms = math.sqrt((1.37e-6 ** 2 + 0.41e-6 ** 2 + 0.05e-6 ** 2) / 2)
    assert row["te_m_rms"] == pytest.approx(truth_rms, rel=2e-2, abs=0)  # 45 periods: not a whole number of cycles
    assert row["t_start_s"] == t[0] and row["t_end_s"] == pytest.approx(t[-1] + 1 / fs, rel=1e-15, abs=0)
    assert row["time_s"] == pytest.approx((t[0] + t[-1] + 1 / fs) / 2, rel=1e-15, abs=0)
    assert row["pinion_speed_rpm"] == pytest.approx(MESH * 60 / 47, rel=1e-15, abs=0) and row["torque_mean"] == 512.5
    # the same from the mesh phase (order tracking: z_p × pinion angle)
    row2 = acc.trend_row(t, {"te_m": x}, harmonics=3, mesh_phase=ph)
    assert row2["te_m_h1"] == pytest.approx(row["te_m_h1"], rel=1e-9, abs=0)
    with pytest.raises(InputError, match="less than one mesh period"):
        acc.trend_row(t[:30], {"te_m": x[:30]}, harmonics=3, mesh_hz=MESH)


def test_trends_over_blocks_equal_one_row_per_interval():
    """Trends taken in uneven blocks give, per 0.25 s interval, the trend row of that interval,
    also where the amplitude and the speed drift (run-in) and across a gap."""
    fs = 20_000.0
    n = 40_000
    rng = np.random.default_rng(59)
    t = np.arange(n) / fs + 3.0
    t[23_000:] += 0.5                                   # a gap of 0.5 s
    f = MESH * (1 + 0.01 * (t - 3.0))                   # slow speed drift
    ph = 2 * np.pi * np.cumsum(f) / fs
    amp = 1.37e-6 * (1 + 0.2 * (t - 3.0))
    x = amp * np.sin(ph) + 0.1e-6 * rng.standard_normal(n)
    speed = f * 60 / 47
    tr = [acc.Trends(2, interval_s=0.25) for _ in range(2)]
    cuts = np.concatenate(([0], _cuts(n, rng, 13), [n]))
    for j in range(cuts.size - 1):
        a, b = cuts[j], cuts[j + 1]
        tr[j % 2].add(t[a:b], {"te_m": x[a:b]}, mesh_phase=ph[a:b], speeds={"pinion_speed_rpm": speed[a:b]})
    tr[0].add_scalar("oil_temperature", np.arange(3.0, 5.5, 0.1), 313.15 + np.arange(25) * 0.01)
    res = tr[0].merge(tr[1]).result()
    rows = res["rows"]
    j = np.floor(t / 0.25).astype(int)
    assert [r["t_start_s"] for r in rows] == pytest.approx([t[j == k][0] for k in np.unique(j)], rel=1e-15, abs=0)
    assert res["short_intervals"] == 0
    for r in rows:
        m = (t >= r["t_start_s"]) & (t < r["t_end_s"] - 1e-9)
        assert m.sum() == 5000 or m.sum() < 5000 and r["t_end_s"] - r["t_start_s"] < 0.25
        if m.sum() == 5000:                               # a whole interval: the trend row of its samples
            one = acc.trend_row(t[m], {"te_m": x[m]}, harmonics=2, mesh_phase=ph[m],
                                speeds={"pinion_speed_rpm": speed[m]})
            for key in ("te_m_rms", "te_m_h1", "te_m_h2", "pinion_speed_rpm"):
                assert r[key] == pytest.approx(one[key], rel=1e-12, abs=0), key   # summation order
        # independent truth: the amplitude at the interval's centre (linear drift)
        assert r["te_m_h1"] == pytest.approx(1.37e-6 * (1 + 0.2 * (r["time_s"] - 3.0)), rel=2e-2, abs=0)
    temps = [r.get("oil_temperature_mean") for r in rows]
    assert temps[0] == pytest.approx(313.15 + 0.01 * 1, abs=1e-9)       # 3.0, 3.1, 3.2 → mean 3.1 s


# --------------------------------------------------------------------------- against derive itself
@pytest.fixture(scope="module")
def derived():
    """rigpipe.derive.apply_chain on seed 003's pair at 1000 rpm (the inputs of test_derive_outputs)
    with a dropped block: two contiguous segments, derived separately and concatenated."""
    from rigpipe.derive import ProcessingChain, apply_chain

    zp, zg, rpm, rb = 47, 19, 1000.0, (0.134264, 0.054277)
    rng = np.random.default_rng(7)
    fm = zp * rpm / 60
    ch = ProcessingChain().resolved(fm, {"pinion": rpm / 60, "gear": rpm / 60 * zp / zg})
    n = int(2.2 * ch.rate_hz)
    t = np.arange(n) / ch.rate_hz
    cut = int(1.3 * ch.rate_hz)
    t[cut:] += 0.05                                                  # 50 ms dropped
    wp = 2 * np.pi * rpm / 60
    pa = wp * t + 2e-6 / rb[0] * np.sin(2 * np.pi * fm * t) + 1e-5 * np.sin(wp * t)
    ga = wp * zp / zg * t
    accel = {"acc1_loa": 3.0 * np.sin(2 * np.pi * fm * t) + 0.2 * rng.standard_normal(n)}
    res = apply_chain(ch, time_s=t, pinion_angle=pa, gear_angle=ga, accelerations=accel, base_radii=rb,
                      teeth=(zp, zg), segments=[(0, cut), (cut, n)])
    ts = res.signals["time_s"]
    brk = np.flatnonzero(np.diff(ts) > 1.5 / res.chain.rate_hz) + 1
    segs = list(zip(np.concatenate(([0], brk)).tolist(), np.concatenate((brk, [ts.size])).tolist()))
    assert len(segs) == 2
    return res, segs


def _spec(res, name, kind):
    s = res.spectra[(res.spectra["signal"] == name) & (res.spectra["kind"] == kind)]
    return s["x"].to_numpy(), s["value"].to_numpy()


def test_accumulators_reproduce_derive_metrics_and_spectra(derived):
    """The parameters derive uses (chain resolution, windows, overlap, samples per revolution)
    plugged into the accumulators give derive's own metrics and spectra from uneven blocks."""
    res, segs = derived
    ch, fs, sig = res.chain, res.chain.rate_hz, res.signals
    rng = np.random.default_rng(61)
    n = sig["time_s"].size
    for name in ("te_m", "loa_acceleration_m_s2", "acc1_loa_m_s2"):
        x = sig[name]
        m = res.metrics["signals"][name]
        mom = acc.Moments(name=name)
        amp = acc.AmplitudeSpectrum(fs, ch.resolution_hz, window=ch.spectrum_window, overlap=ch.overlap,
                                    average=ch.averaging, segments=segs, name=name)
        psd = acc.PSD(fs, ch.resolution_hz, window=ch.psd_window, overlap=ch.overlap, average=ch.averaging,
                      segments=segs, name=name)
        spr = {s: int(2 * round(fs / ch.shaft_hz[s] / 2)) for s in ("pinion", "gear")}
        tsa = {s: acc.TSA(spr[s], segs, name=name) for s in spr}
        orders = {s: acc.OrderSpectrum(spr[s], ch.order_resolution, segs, name=name) for s in spr}
        need = max(amp.needs_overlap_samples, psd.needs_overlap_samples,
                   *(int((o.needs_overlap_revolutions + 0.1) * fs / ch.shaft_hz[s]) for s, o in orders.items()))
        for a, b, own in _blocks(0, n, rng, 7, need):
            mom.add(x[own[0]:own[1]], own[0])
            amp.add(x[a:b], a, own=own)
            psd.add(x[a:b], a, own=own)
            for s in spr:
                tsa[s].add(x[a:b], sig[f"{s}_angle_rad"][a:b], a, own=own)
                orders[s].add(x[a:b], sig[f"{s}_angle_rad"][a:b], a, own=own)
        got = mom.result()
        # the mean of TE / accelerations is ~0: compare it on the scale of the fluctuation
        assert got["mean"] == pytest.approx(m["mean"], rel=RTOL, abs=RTOL * m["rms"]), name
        for key in ("rms", "kurtosis", "crest_factor", "peak_to_peak"):
            assert got[key] == pytest.approx(m[key], rel=RTOL, abs=0), (name, key)
        for kind, a_ in (("amplitude", amp), ("psd", psd)):
            f0, v0 = _spec(res, name, kind)
            f, v = a_.result()
            np.testing.assert_array_equal(f, f0)
            np.testing.assert_allclose(v, v0, rtol=RTOL, atol=0, err_msg=f"{name} {kind}")
        harm = acc.mesh_harmonics(amp, ch.mesh_hz, ch.harmonics, shaft_hz=ch.shaft_hz, n_sidebands=ch.n_sidebands,
                                  max_hz=ch.cutoff_hz)
        assert [h["amplitude"] for h in harm] == pytest.approx([h["amplitude"] for h in m["harmonics"]], rel=RTOL, abs=0)
        nf = acc.noise_floor(psd, mom, ch.mesh_hz, ch.cutoff_hz, shaft_hz=ch.shaft_hz, n_sidebands=ch.n_sidebands)
        assert nf["empirical"] == pytest.approx(m["noise_floor"]["empirical"], rel=RTOL, abs=0)
        for s in spr:
            _, v0 = _spec(res, name, f"tsa_{s}")
            av, R = tsa[s].result()
            assert R == m[f"tsa_{s}_revolutions"]
            np.testing.assert_allclose(av, v0, rtol=0, atol=RTOL * np.max(np.abs(x)), err_msg=f"{name} tsa {s}")
            o0, v0 = _spec(res, name, f"order_{s}")
            o, v = orders[s].result()
            np.testing.assert_array_equal(o, o0)
            # derive feeds the same OrderSpectrum other blocks, so its Welch windows are summed in
            # other batches: float64 summation order, ~1e-16 of the largest term per bin. Near-empty
            # bins (1e-13 of the peak) differ relatively by up to 1e-6 (9.6e-20 m measured when derive
            # had its own code), so the absolute tolerance is tied to the peak: 1e-12 × max.
            np.testing.assert_allclose(v, v0, rtol=RTOL, atol=1e-12 * np.max(v0), err_msg=f"{name} order {s}")


def test_trends_partial_interval_with_a_static_value():
    """An axial probe's 43 µm stand-off with a 1 µm mesh line, only the last 30 % / 5 % of a
    lattice interval present (record start, --from, a gap): the fit removes the static value
    exactly (a Hann projection 2|Σ w·x·e^{-iφ}|/Σ w would read it +12 % / −65 % off)."""
    fs, T = 20_000.0, 1.0
    for frac in (0.3, 0.05):
        t = (1 - frac) * T + 17.0 + np.arange(int(frac * T * fs)) / fs
        ph = 2 * np.pi * MESH * t
        x = 4.3e-5 + 1.0e-6 * np.sin(ph + 0.4)
        tr = acc.Trends(2, interval_s=T)
        tr.add(t, {"axial_displacement_m": x}, mesh_phase=ph)
        row = tr.result()["rows"][0]
        assert row["t_start_s"] == t[0] and row["t_end_s"] == pytest.approx(18.0, rel=1e-12, abs=0)
        # exact model: only the normal equations' rounding (condition ~1e2..1e4)
        assert row["axial_displacement_m_h1"] == pytest.approx(1.0e-6, rel=1e-9, abs=0), frac
        assert row["axial_displacement_m_h2"] < 1e-15
