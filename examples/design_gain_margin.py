"""Design a gain with a stated damping margin, then verify it by simulation.

On paper 001's PEB dual-user design with local damping ``Bd = 1 N s/m`` at every robot, find the
largest position gain of master 2 (``controller.Kp.1``, N/m) that keeps a damping margin of at least
0.5 N s/m, by bisection on the exact test (what ``teleop design`` does). Then run the design in
MuJoCo under the passive terminations that destabilize a gain beyond the boundary.
"""

# %%
import os
from functools import cache
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import teleop

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

BASE = {"controller.Bd": [1.0, 1.0, 1.0]}
TARGET = 0.5  # N s/m


@cache  # each gain is checked once, however often it is printed or compared below
def margin(kp: float) -> float:
    """Damping margin (N s/m) of the design with master 2's position gain ``kp`` (N/m)."""
    return teleop.check(teleop.load("dual-user-peb", **BASE, **{"controller.Kp.1": kp})).damping_margin


# %%
lo, hi = 5.0, 100.0
print(f"margin at {lo} N/m: {margin(lo):.4g} N s/m, at {hi} N/m: {margin(hi):.4g} N s/m")
assert margin(lo) >= TARGET > margin(hi)
for _ in range(12):
    mid = 0.5 * (lo + hi)
    lo, hi = (mid, hi) if margin(mid) >= TARGET else (lo, mid)
kp = lo
print(f"largest Kp.1 with margin >= {TARGET} N s/m: {kp:.4g} N/m (margin {margin(kp):.4g} N s/m)")

# %% [markdown]
# Verification by simulation. A gain beyond the boundary (100 N/m) is refused by the gate, which
# returns a *witness*: passive terminations, one per port, under which the closed loop has a pole in
# the right half-plane. Simulate both designs with those same passive terminations: the refused one
# grows at the rate of the witness pole, the designed one stays bounded.

# %%
bad = teleop.check(teleop.load("dual-user-peb", **BASE, **{"controller.Kp.1": 100.0}))
print(bad)
w = bad.witness
print(f"witness pole: {w.pole:.4g} (growth rate {w.pole.real:.4g} 1/s), verified: {w.verified}")
terms = {
    f"ports.{port}.termination": {"type": "tf", "entries": t}
    for port, t in zip(("h1", "h2", "e"), w.terminations, strict=True)
}
kick = {"ports.h1.input": {"type": "step", "amplitude": 1.0}}  # a constant push by operator 1 (N)


def run(kp: float) -> teleop.RunResult:
    sc = teleop.load("dual-user-peb", **BASE, **terms, **kick, **{"controller.Kp.1": kp})
    return teleop.simulate(sc, duration=15.0, allow_unstable=True)


good_run, bad_run = run(kp), run(100.0)
print(good_run)
print(bad_run)


def envelope_growth(r: teleop.RunResult) -> float:
    """Growth rate (1/s) of the slave's velocity envelope: log of the peak ratio of the last two
    thirds of the run (the first third holds the decaying transients)."""
    x = np.abs(r.velocity["e"][:, 0])
    n = len(x) // 3
    mid, end = slice(n, 2 * n), slice(2 * n, None)
    return float(np.log(x[end].max() / x[mid].max()) / (r.t[end].mean() - r.t[mid].mean()))


g_good, g_bad = envelope_growth(good_run), envelope_growth(bad_run)
print(f"measured growth: designed {g_good:.3g} 1/s, refused {g_bad:.3g} 1/s (witness {w.pole.real:.3g} 1/s)")
assert g_good < 0 < g_bad

# %%
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
ax.plot(bad_run.t, bad_run.velocity["e"][:, 0], label="Kp.1 = 100 N/m (refused)")
ax.plot(good_run.t, good_run.velocity["e"][:, 0], label=f"Kp.1 = {kp:.3g} N/m (designed)")
ax.set_xlabel("time t (s)")
ax.set_ylabel("slave velocity (m/s)")
ax.set_title("both under the witness's passive terminations")
ax.legend()
fig.savefig(OUT / "design_gain_margin.png", dpi=100)
