"""The Python-interface snippet of the documentation (docs/getting-started.md), run as written, then each
line's result checked. .ci/run executes it with the wheel installed in a fresh venv, outside the checkout."""
# ruff: noqa: E401, E402, I001  (the snippet is kept exactly as the issue and the docs write it)

import teleop, analysis, control

sc = teleop.load("dual-user-peb")  # bundled name or a path to a TOML file
sc = teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5]})  # overrides, same rules as --set
rep = teleop.check(sc)  # report: .decision ("pass"|"pass-marginal"|"refuse"), .verdict,
#   .damping_margin, .passive, .witness, .to_json()
res = teleop.simulate(sc, duration=2.0, record=None, allow_unstable=False)
# result: .t (s), .position/.velocity/.force (port -> array),
#   .energy (port -> array, and "total"), .diverged, .summary (dict)
z = teleop.linearize(sc)  # the closed-loop teleoperator as an analysis.NPort
g = z.to_control()  # a python-control MIMO TransferFunction (exact, delays as a
#   documented error unless approximated on request)
net = analysis.NPort.from_control(control.tf([[[1, 0]]], [[[1, 2]]]))
a = analysis.analyze(net)  # .absolute_stability.verdict, .damping_margin, .mu_peak,
#   .passivity.verdict, .criteria[...]
fig = a.plot()  # matplotlib: mu and damping margin over frequency, boundaries marked
res.plot()  # energy per port and positions, as `teleop reproduce` draws them
# ---- what each line returned
from teleop.scenario import Scenario

assert isinstance(sc, Scenario) and sc.controller["Kp"] == [5, 100, 5]
assert rep.decision in ("pass", "pass-marginal", "refuse") and rep.decision == "refuse"
assert rep.verdict == "unstable" and rep.damping_margin < 0 and rep.passive is False and rep.witness.verified
assert isinstance(rep.to_json(), dict) and rep.to_json()["gate"] == "refuse"
assert res.t.ndim == 1 and set(res.position) == {"h1", "h2", "e"} and "total" in res.energy
assert res.diverged is False and isinstance(res.summary, dict)
assert isinstance(z, analysis.NPort) and z.ports == (1, 1, 1)
assert isinstance(g, control.TransferFunction) and g.ninputs == 3
assert a.absolute_stability.verdict == "marginal" and a.damping_margin == 0.0 and abs(a.mu_peak - 1) < 1e-9
assert a.passivity.verdict == "passive" and "llewellyn" in a.criteria
import matplotlib.figure

assert isinstance(fig, matplotlib.figure.Figure)
ok = teleop.simulate("dual-user-peb", duration=2.0)  # a design the gate passes: simulated
assert ok.status == "completed" and ok.t.shape == (2001,) and ok.energy["total"].min() > -1e-9
print("snippet OK:", rep, res, ok, sep="\n")
