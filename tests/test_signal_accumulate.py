"""Accumulators of rigpipe.signal.accumulate against the whole-array functions of rigpipe.signal.

Truth: the existing whole-record functions (metrics.summary, spectra.amplitude_spectrum / psd /
tsa / order_spectrum, metrics.speed_binned_rms) on the concatenation, and for the trend row a
synthetic sine of known amplitude. Data is split into random uneven blocks (seeded), with gaps
(segments) and blocks given out of order and spread over several accumulators that are merged.

Tolerances: the accumulators compute the same quantities with another float64 summation order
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
        assert m[key] == pytest.approx(truth[key], rel=RTOL), key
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
        assert m.result()[key] == pytest.approx(truth[key], rel=1e-9), key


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
        assert g["amplitude"] == pytest.approx(t["amplitude"], rel=RTOL)
        assert g["f_found"] == pytest.approx(t["f_found"], rel=RTOL)
    # independent check of the plumbing: the 1.37 µm line is read as 1.37 µm (flat-top, < 0.1 %)
    assert got[0]["amplitude"] == pytest.approx(1.37e-6, rel=2e-3)
    fp, P = spectra.psd(x, FS, res)
    emp = noise.empirical_floor(fp, P, MESH, 2000.0, shaft_hz={"pinion": 13.1})
    nf = acc.noise_floor(p, mom, MESH, 2000.0, shaft_hz={"pinion": 13.1})
    assert nf["empirical"] == pytest.approx(emp, rel=RTOL)
    assert nf["snr_db"] == pytest.approx(noise.snr_db(met.summary(x)["rms"], emp), rel=RTOL)
