"""Figure 9: the stiction inverse (6)/(8) on a test signal, fS = 3, fD = 1.5, M = 1.99.

The signal's steps exceed M (fS - fD) until 1500 s (inside the domain (7): chi = u~
exactly), then it is a sine, which leaves the domain: the inversion is incomplete.
"""
from pathlib import Path

import numpy as np

from ..valves import HeStiction
from .common import write_outputs


def test_signal(fs=3.0, fd=1.5, M=1.99, T=3000):
    t = np.arange(T)
    w = M * (fs - fd)
    signs = np.array([1, 1, -1, 1, -1, -1, 1, 1])
    jumps = 1.5 * w * signs[(t // 100) % len(signs)] * (t % 100 == 0) * (t > 0)
    steps = 50.0 + np.cumsum(jumps)
    return t.astype(float), np.where(t < 1500, steps,
                                     steps[1499] + 5.0 * np.sin(2 * np.pi * (t - 1500) / 300))


def run(out_dir=None, quick=False, progress=False):
    law = HeStiction(3.0, 1.5, 1.99)
    t, ut = test_signal()
    u, chi = np.empty_like(ut), np.empty_like(ut)
    x = ut[0]
    for k in range(len(ut)):
        u[k] = law.inverse(ut[k], ut[k - 1] if k else ut[0])
        x = chi[k] = law.step(x, u[k])
    err = np.abs(chi - ut)
    data = {"study": "fig9", "max_error_before_1500s": float(err[t < 1500].max()),
            "max_error_after_1500s": float(err[t >= 1500].max()),
            "in_domain_before_1500s": bool(law.in_domain(ut[1:1500], ut[:1499]).all())}
    text = ("Figure 9 (stiction inverse, fS = 3, fD = 1.5)        ours      paper\n"
            f"  |chi - u~| max before 1500 s                  {data['max_error_before_1500s']:8.2e}   0 (exact)\n"
            f"  |chi - u~| max after 1500 s                   {data['max_error_after_1500s']:8.3f}   > 0 (incomplete)")
    if out_dir is not None:
        from ..plotting import plot_fig9
        write_outputs(out_dir, "fig9", data, text, zip(t, ut, u, chi),
                      ["t", "u_tilde", "u", "chi"])
        plot_fig9(t, ut, u, chi, Path(out_dir) / "fig9.png")
    return data, text
