"""Analyse a two-port typed in by hand: absolute stability, damping margin, passivity, mu.

A master and a slave mass (``m1``, ``m2``, kg) coupled by a spring-damper controller ``(k + b s)/s``
with local damping ``d`` at each robot. With forces in N and velocities in m/s, its impedance is

    Z(s) = [[m1 s + d + (k + b s)/s,  -(k + b s)/s],
            [-(k + b s)/s,            m2 s + d + (k + b s)/s]]

Reciprocal and passive; the damping margin is ``d`` (``He Z = d I + b [[1, -1], [-1, 1]]``, whose
smallest eigenvalue is ``d``).
"""

# %%
import os
from pathlib import Path

import control
import numpy as np

import analysis

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

m1, m2, k, b, d = 0.7, 0.5, 50.0, 5.0, 0.3  # kg, kg, N/m, N s/m, N s/m

# %% [markdown]
# Entries are polynomial coefficients in s, highest power first: ``m1 s + d + (k + b s)/s`` is
# ``(m1 s^2 + (d + b) s + k) / s``.

# %%
net = analysis.NPort.from_rational(
    [
        [([m1, d + b, k], [1, 0]), ([-b, -k], [1, 0])],
        [([-b, -k], [1, 0]), ([m2, d + b, k], [1, 0])],
    ],
    names=["master", "slave"],
)
print(net)

# %%
a = analysis.analyze(net)
print(a)
print("absolute stability:", a.absolute_stability.verdict)
print(f"damping margin: {a.damping_margin:.6g} N s/m (by hand: {d} N s/m)")
print(f"mu peak: {a.mu_peak:.6g}")
print("passivity:", a.passivity.verdict)
for name, c in a.criteria.items():
    print(f"  {name:16s} {c.verdict:15s} {c.detail}")
assert a.verdict == "stable" and abs(a.damping_margin - d) < 1e-6 and a.passive

# %% [markdown]
# The same network as a python-control transfer matrix, and back.

# %%
g = net.to_control()
w = np.logspace(-1, 3, 5)
resp = control.frequency_response(g, w, squeeze=False)
print("max |Z - python-control|:", np.max(np.abs(np.moveaxis(resp.complex, -1, 0) - net.freqresp(w))))
same = analysis.NPort.from_control(g)
print(analysis.analyze(same).verdict)

# %% [markdown]
# Remove the local damping: the network becomes lossless at the common mode, marginal.

# %%
lossless = analysis.NPort.from_control(
    control.tf([[[m1, b, k], [-b, -k]], [[-b, -k], [m2, b, k]]], [[[1, 0], [1, 0]], [[1, 0], [1, 0]]])
)
print(analysis.analyze(lossless))

# %%
fig = a.plot()
fig.savefig(OUT / "analyze_by_hand.png", dpi=100)
print("figure:", OUT / "analyze_by_hand.png")
