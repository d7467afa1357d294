"""A stability map: the exact verdict and damping margin over two controller gains.

Paper 001's PEB dual-user design with local damping ``Bd = 1 N s/m`` at every robot, swept over
master 2's position gain ``controller.Kp.1`` (N/m) and velocity gain ``controller.Kv.1`` (N s/m).
Every cell is the exact absolute-stability test of the continuous-time closed loop (batched over
cells): what ``teleop sweep --basis continuous`` computes (the default basis, ``sampled``, decides
each cell on the loop as simulated at its ``dt``, one cell at a time).
"""

# %%
import os
from pathlib import Path

import numpy as np

import teleop

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

sc = teleop.load("dual-user-peb", **{"controller.Bd": [1.0, 1.0, 1.0]})
kp = np.linspace(1.0, 100.0, 14)
kv = np.linspace(0.5, 40.0, 14)
m = teleop.stability_map(sc, basis="continuous", **{"controller.Kp.1": kp, "controller.Kv.1": kv})
print(m)

# %% [markdown]
# ``m.map.verdict`` and ``m.map.margin`` have the grid's shape (Kp.1 along the first axis). The largest
# margin, and a spot check of one cell against the full gate:

# %%
i, j = np.unravel_index(np.argmax(m.map.margin), m.map.margin.shape)
print(f"largest margin {m.map.margin[i, j]:.4g} N s/m at Kp.1 = {kp[i]:.3g} N/m, Kv.1 = {kv[j]:.3g} N s/m")
one = teleop.check(
    teleop.load(
        sc.path, **{"controller.Bd": [1.0, 1.0, 1.0], "controller.Kp.1": kp[i], "controller.Kv.1": kv[j]}
    )
)
print("the gate on that cell:", one.verdict, f"{one.damping_margin:.4g} N s/m")
assert one.verdict == m.map.verdict[i, j] and abs(one.damping_margin - m.map.margin[i, j]) < 1e-3

# %%
fig = m.plot()
fig.savefig(OUT / "stability_map.png", dpi=100)
