"""Paper 002's design and the corrected one: why the "stable" design diverges, and the fix.

``two-handed-3dof`` is paper 002's Table 1 design (a 1-DOF and a 2-DOF master driving a 3-DOF
slave, ``k_pmyz = 30``), which the paper calls stable. Its block two-port theorem tests leading
principal minors with ``>= 0``, which does not test semidefiniteness; the slave's local x-z coupling
(``k_psxz = 15``, ``k_vsxz = 20``) has no matching entry in the masters' coupling, and the design is
unstable, unterminated even. ``two-handed-3dof-fixed`` removes that coupling and adds 10 N s/m of
local damping: strictly stable with a 10 N s/m damping margin.
"""

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt

import teleop

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

paper = teleop.check("two-handed-3dof")
fixed = teleop.check("two-handed-3dof-fixed")
for rep in (paper, fixed):
    print(rep)
    crit = rep.analysis.criteria["block_two_port"]
    print(f"  paper 002's theorem (corrected): {crit.verdict}: {crit.detail}")
print("witness of the paper's design:", paper.witness)

# %% [markdown]
# Both in MuJoCo for 6 s (the paper's design needs ``allow_unstable``: the gate refuses it).

# %%
runs = {
    "paper 002 (k_pmyz = 30)": teleop.simulate("two-handed-3dof", duration=6.0, allow_unstable=True),
    "corrected": teleop.simulate("two-handed-3dof-fixed", duration=6.0),
}
for name, r in runs.items():
    print(f"{name}: {r.status}; total energy min {r.energy['total'].min():.4g} J")
assert runs["paper 002 (k_pmyz = 30)"].diverged and runs["corrected"].status == "completed"

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
for ax, (name, r) in zip(axes, runs.items(), strict=True):
    for port in ("m1", "m2", "slave"):
        ax.plot(r.t, r.energy[port], label=port)
    ax.plot(r.t, r.energy["total"], "k", label="total")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_title(f"{name}: {r.status}")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("energy E(t) (J)")
    ax.legend(fontsize=8)
fig.savefig(OUT / "paper002_corrected.png", dpi=100)
