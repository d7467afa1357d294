"""Load your own MuJoCo device and linearize it at a port.

A user-written MJCF: a 2-DOF Cartesian stage (two slide joints, x then y), each axis with a motor,
joint damping and a spring to its rest position. Declared as one 2-DOF port ``tip`` (the custom text
``port:NAME`` listing the joints it spans). Its impedance at the port is
``Z(s) = M s + B + K / s`` with the masses, dampers and springs of the file: checked here by hand.
"""

# %%
import os
import tempfile
from pathlib import Path

import control
import numpy as np

import analysis
import teleop

OUT = Path(os.environ.get("TELEOP_FIGURES", "figures"))
OUT.mkdir(parents=True, exist_ok=True)

MJCF = """
<mujoco model="stage">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <custom><text name="port:tip" data="joint x y"/></custom>
  <worldbody>
    <body name="carriage">
      <joint name="x" type="slide" axis="1 0 0" damping="2" stiffness="40" armature="0.05"/>
      <geom type="box" size="0.1 0.05 0.02" mass="1.5"/>
      <body name="table">
        <joint name="y" type="slide" axis="0 1 0" damping="1" stiffness="10"/>
        <geom type="box" size="0.05 0.05 0.02" pos="0 0 0.04" mass="0.5"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x"/>
    <motor joint="y"/>
  </actuator>
</mujoco>
"""
path = Path(tempfile.mkdtemp()) / "stage.xml"
path.write_text(MJCF)

# %%
z = teleop.linearize(path, port="tip")
print(z)

# %% [markdown]
# By hand: the x joint carries both bodies (2 kg plus 0.05 kg of armature), the y joint the table
# (0.5 kg). Diagonal ``M = diag(2.05, 0.5)`` kg, ``B = diag(2, 1)`` N s/m, ``K = diag(40, 10)`` N/m.

# %%
w = np.array([0.5, 3.0, 20.0])
s = 1j * w[:, None, None]
M, B, K = np.diag([2.05, 0.5]), np.diag([2.0, 1.0]), np.diag([40.0, 10.0])
by_hand = M * s + B + K / s
err = np.max(np.abs(z.freqresp(w) - by_hand) / np.abs(by_hand).max())
print(f"relative difference to M s + B + K/s: {err:.2e}")
assert err < 1e-6

# %% [markdown]
# The device as a python-control system, and its own verdicts: passive, with a damping margin
# equal to the smaller joint damping (1 N s/m).

# %%
g = z.to_control()
print(g)
resp = control.frequency_response(g, w, squeeze=False)
print("python-control agrees:", np.allclose(np.moveaxis(resp.complex, -1, 0), z.freqresp(w), rtol=1e-10))
a = analysis.analyze(z)
print(a)
assert a.passive and abs(a.damping_margin - 1.0) < 1e-6

# %%
fig = a.plot()
fig.savefig(OUT / "own_device.png", dpi=100)
