"""The report draws every quantity into one reused figure (rigpipe.report.html.signal_figure):
the picture must be byte-identical to a freshly made figure's, whatever was drawn before it
(a log spectrum, then a spectrum with no positive values, then a quantity with no mesh
frequency and no finite samples: the limits must not be left over from the one before)."""
import math

import numpy as np

from rigpipe.compare.table import SignalPair
from rigpipe.report.html import figure_signal, signal_figure


def _pair(q, unit, scale, fm, positive=True):
    fs = 20000.0
    t = np.arange(4000) / fs
    x = scale * np.sin(2 * np.pi * fm * t)
    f = np.linspace(0, 5000, 2001)
    a = scale * np.exp(-((f - fm) / 20.0) ** 2) + (scale * 1e-3 if positive else 0.0)
    return SignalPair(q, unit, t, x, 0.9 * x, f, a if positive else np.zeros_like(f), 0.8 * a if positive else
                      np.zeros_like(f), fm, 3.5 * fm, [(fm, scale)], [(fm, 0.8 * scale)])


def test_reused_figure_gives_the_same_png():
    pairs = [_pair("loa_acc", "m/s^2", 12.0, 783.3), _pair("te", "m", 2e-6, 600.0, positive=False),
             _pair("axial_disp", "m", 5e-5, math.nan)]
    fresh = [figure_signal(p) for p in pairs]
    fig = signal_figure()
    reused = [figure_signal(p, fig=fig) for p in pairs] + [figure_signal(pairs[0], fig=fig)]
    import matplotlib.pyplot as plt

    plt.close(fig)   # left open, it is counted by later tests in the same worker (test_plot's window test)
    assert reused[:3] == fresh and reused[3] == fresh[0]
    assert len(set(fresh)) == 3                           # three different pictures
