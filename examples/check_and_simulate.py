"""Check a bundled design with the stability gate, simulate it in MuJoCo, plot its energy.

``dual-user-peb`` is paper 001's dual-user PEB design (two users sharing one slave, alpha = 1/2):
passive but only marginally (a free common mode), so the gate passes it with a warning.
"""

# %%
import os
from pathlib import Path

import numpy as np

import teleop

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

print(teleop.scenarios())
sc = teleop.load("dual-user-peb")
print(sc)

# %%
rep = teleop.check(sc)
print(rep)
print("decision:", rep.decision, "| verdict:", rep.verdict, "| passive:", rep.passive)
print(f"damping margin: {rep.damping_margin:.6g} N s/m")
print("reason:", rep.reason)

# %%
res = teleop.simulate(sc, duration=5.0)
print(res)
for port, e in res.energy.items():
    print(f"  {port:6s} E(T) = {e[-1]: .6f} J   min E = {e.min(): .6f} J")
# a passive teleoperator cannot give out more energy than it took in: the total stays >= 0
assert res.energy["total"].min() > -1e-9

# %%
fig = res.plot()
fig.savefig(OUT / "check_and_simulate.png", dpi=100)
print("summary keys:", sorted(res.summary))
print("figure:", OUT / "check_and_simulate.png")

# %% [markdown]
# The same scenario with master 2's position gain raised to 100 N/m is refused: the gate finds
# passive terminations that destabilize it (the witness), and nothing is simulated.

# %%
bad = teleop.check(teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5]}))
print(bad)
print("witness:", bad.witness)
print("pole real part (1/s):", np.real(bad.witness.pole))
