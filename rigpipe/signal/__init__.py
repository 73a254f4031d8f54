"""Pure signal-processing functions over arrays (scipy.signal style).

No hidden state, no I/O: every function takes explicit arrays and parameters
and returns arrays (or small dicts of arrays). The derive step
(:mod:`rigpipe.derive`) chains them.

Modules
-------
encoder        edge times and angles, position counts, graduation correction
resample       uniform grids, sampling-rate choice, PCHIP, anti-alias decimation, angle domain
differentiate  band-limited differentiation (FIR, Savitzky-Golay, spectral)
loa            transmission error, line-of-action acceleration, accelerometers, axial probe
metrics        mean, RMS, std, peak-to-peak, kurtosis, crest factor
spectra        amplitude spectrum, Welch PSD, mesh harmonics, sidebands, order spectrum, TSA
noise          encoder noise floor (closed form and empirical), SNR
accumulate     the same metrics and spectra block by block for long records (add / merge / result), trend rows
"""
