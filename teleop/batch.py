"""Batched simulation: one scenario against many sampled operators, environments and gains, in lockstep.

Variants
--------
A variant is the base scenario plus a list of ``--set`` overrides (:func:`teleop.scenario.load_scenario`),
so every sample is re-runnable alone with ``teleop run SCENARIO --set ...`` (:func:`rerun_command`).
The overrides come from distributions (:func:`parse_vary`, ``KEY=KIND:ARGS``):

``uniform:LO:HI``, ``loguniform:LO:HI`` (``LO > 0``), ``normal:MEAN:STD``, ``choice:A,B,...``,
``const:VALUE``.

By default (:func:`default_variation`) every port whose termination is an ``msd`` or a ``tf`` is
re-terminated by a passive human arm or environment ``T = m s + b + k/s`` with ``m`` uniform in
:data:`HUMAN_ARM` ``[0.05, 2] kg``, ``b`` in ``[0.5, 40] N s/m`` and ``k`` in ``[0, 1000] N/m``. A
``--vary ports.P.termination.m=...`` (``b``, ``k``) replaces that coefficient's distribution and makes
port ``P`` an ``msd`` port if it was not; any other key (``controller.alpha``, ``controller.Kp.1``,
``duration``) is drawn and written as its own override. Draws are made in a fixed order (samples, then
keys as given) from ``numpy.random.default_rng(seed)``.

The batched loop
----------------
:class:`teleop.sim.batch.BatchSimulation` steps the variants in lockstep, each from its own compiled
plan, with the single run's measurements and checks (each sample bit-identical to its run alone).
"""

from __future__ import annotations

import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from analysis.exact import ExactResult, absolute_stability
from analysis.frequency import frequency_grid
from teleop.errors import UserError
from teleop.gate import decide, sampled_check
from teleop.scenario import Scenario, load_scenario
from teleop.sim.batch import BatchSimulation
from teleop.system import System, build_system

__all__ = [
    "HUMAN_ARM",
    "Distribution",
    "parse_vary",
    "default_variation",
    "draw_overrides",
    "rerun_command",
    "BatchSimulation",
    "simulate_variants",
    "ENERGY_TOL",
    "gate_variants",
    "run_chunk",
    "aggregate",
    "disagreements",
    "worst_samples",
]

ENERGY_TOL = 1e-9
"""Energy (J, relative to ``max(1, peak energy)``) below which a sample's energy counts as negative."""

_DIST_KINDS = ("uniform", "loguniform", "normal", "choice", "const")


@dataclass(frozen=True)
class Distribution:
    """A distribution of one scenario value.

    Attributes
    ----------
    kind
        One of ``uniform``, ``loguniform``, ``normal``, ``choice``, ``const``.
    args
        ``(lo, hi)``, ``(lo, hi)``, ``(mean, std)``, the choices, or ``(value,)``.
    """

    kind: str
    args: tuple[float, ...]

    def sample(self, rng: np.random.Generator) -> float:
        """One draw."""
        a = self.args
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "loguniform":
            return float(np.exp(rng.uniform(np.log(a[0]), np.log(a[1]))))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "choice":
            return float(a[int(rng.integers(len(a)))])
        return float(a[0])

    def __str__(self) -> str:
        sep = "," if self.kind == "choice" else ":"
        return f"{self.kind}:{sep.join(repr(x) for x in self.args)}"


HUMAN_ARM: dict[str, Distribution] = {
    "m": Distribution("uniform", (0.05, 2.0)),
    "b": Distribution("uniform", (0.5, 40.0)),
    "k": Distribution("uniform", (0.0, 1000.0)),
}
"""Default passive human-arm / environment coefficients of ``T = m s + b + k/s`` (kg, N s/m, N/m)."""


def _numbers(text: str, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"--vary {what}: {text!r} is not a list of numbers") from None


def parse_vary(text: str) -> tuple[str, Distribution]:
    """``"KEY=KIND:ARGS"`` -> ``(KEY, Distribution)`` (see the module docstring).

    Raises
    ------
    UserError
        A malformed entry, an unknown kind, bad bounds.
    """
    key, sep, spec = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not p for p in key.split(".")):
        raise UserError(f"--vary {text}: expected KEY=KIND:ARGS with a dotted KEY")
    kind, _, rest = spec.strip().partition(":")
    if kind not in _DIST_KINDS:
        raise UserError(f"--vary {text}: unknown distribution {kind!r} (one of {', '.join(_DIST_KINDS)})")
    args = _numbers(rest, text) if kind == "choice" else _numbers(rest.replace(":", ","), text)
    need = {"uniform": 2, "loguniform": 2, "normal": 2, "const": 1}
    if kind in need and len(args) != need[kind]:
        raise UserError(f"--vary {text}: {kind} takes {need[kind]} number(s), got {len(args)}")
    if not args or not all(np.isfinite(args)):
        raise UserError(f"--vary {text}: the arguments must be finite numbers")
    if kind in ("uniform", "loguniform") and not args[0] <= args[1]:
        raise UserError(f"--vary {text}: needs LO <= HI")
    if kind == "loguniform" and args[0] <= 0:
        raise UserError(f"--vary {text}: loguniform needs LO > 0")
    if kind == "normal" and args[1] < 0:
        raise UserError(f"--vary {text}: needs STD >= 0")
    return key, Distribution(kind, args)


def _termination_key(key: str, scn: Scenario) -> tuple[str, str] | None:
    """``ports.P.termination.C`` with ``C`` in ``m, b, k`` -> ``(P, C)``; ``None`` for other keys."""
    parts = key.split(".")
    if len(parts) == 4 and parts[0] == "ports" and parts[2] == "termination" and parts[3] in HUMAN_ARM:
        if parts[1] not in scn.ports:
            raise UserError(f"--vary {key}: the scenario has no port {parts[1]!r} ({', '.join(scn.ports)})")
        return parts[1], parts[3]
    return None


def default_variation(scn: Scenario) -> dict[str, Distribution]:
    """:data:`HUMAN_ARM` on every port terminated by an ``msd`` or a ``tf``.

    Keys are ``ports.P.termination.C`` with ``C`` in ``m, b, k``.
    """
    return {
        f"ports.{name}.termination.{c}": dist
        for name, port in scn.ports.items()
        if port.termination.kind in ("msd", "tf")
        for c, dist in HUMAN_ARM.items()
    }


def draw_overrides(
    scn: Scenario, vary: Sequence[tuple[str, Distribution]], n: int, seed: int, *, defaults: bool = True
) -> list[list[str]]:
    """``n`` lists of ``--set`` overrides, one per sample (see the module docstring).

    Parameters
    ----------
    scn
        The base scenario (its ports decide the default variation).
    vary
        ``(key, distribution)`` pairs from :func:`parse_vary`; they replace the defaults of the same key.
    n, seed
        Number of samples and the seed of ``numpy.random.default_rng``.
    defaults
        Whether to start from :func:`default_variation`.
    """
    table = default_variation(scn) if defaults else {}
    table.update(dict(vary))
    term: dict[str, dict[str, Distribution]] = {}
    other: list[tuple[str, Distribution]] = []
    for key, dist in table.items():
        tk = _termination_key(key, scn)
        if tk is None:
            other.append((key, dist))
        else:
            term.setdefault(tk[0], {})[tk[1]] = dist
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        sets = []
        for port, coeffs in term.items():
            vals = {c: coeffs[c].sample(rng) if c in coeffs else 0.0 for c in HUMAN_ARM}
            body = ", ".join(f"{c} = {v!r}" for c, v in vals.items())
            sets.append(f'ports.{port}.termination={{type = "msd", {body}}}')
        sets += [f"{key}={dist.sample(rng)!r}" for key, dist in other]
        out.append(sets)
    return out


def rerun_command(scenario: str, overrides: Sequence[str], allow_unstable: bool = False) -> str:
    """The ``teleop run`` line that reproduces one sample (shell-quoted)."""
    parts = ["teleop", "run", shlex.quote(scenario)]
    for o in overrides:
        parts += ["--set", shlex.quote(o)]
    if allow_unstable:
        parts.append("--allow-unstable")
    return " ".join(parts)


def simulate_variants(
    scenario: str,
    overrides: Sequence[Sequence[str]],
    nthread: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Load, build and simulate the variants ``scenario --set overrides[i]`` in one batch.

    Returns one summary dict per sample (:meth:`BatchSimulation.run`). Self-contained and picklable
    by name, so that a Dask worker can run a chunk of a sweep (:mod:`teleop.cli.batch`).
    """
    systems = [build_system(load_scenario(scenario, list(o))) for o in overrides]
    return BatchSimulation(systems, nthread).run(progress)


# ---------------------------------------------------------------------- the analysis side
def _exact(system: System) -> ExactResult:
    """The gate's exact test of the teleoperator (as :func:`analysis.verdicts.analyze` calls it)."""
    net = system.teleoperator
    grid = None if net.is_sampled else frequency_grid(net.characteristic_frequencies())
    return absolute_stability(net, grid=grid)


def _controller_key(overrides: Sequence[str]) -> tuple[str, ...]:
    """The overrides that can change the teleoperator (all but terminations and inputs of ports)."""
    return tuple(o for o in overrides if not o.startswith("ports."))


def gate_variants(systems: Sequence[System], overrides: Sequence[Sequence[str]]) -> list[dict[str, Any]]:
    """The gate's verdict and decision for every variant.

    The exact test quantifies over every passive termination, so it depends on the devices and the
    law only: it runs once per distinct controller setting (the overrides outside ``ports.``); the
    sampled-loop check, which the terminations change, runs per variant.
    """
    cache: dict[tuple[str, ...], ExactResult] = {}
    out = []
    for system, ov in zip(systems, overrides, strict=True):
        key = _controller_key(ov)
        if key not in cache:
            cache[key] = _exact(system)
        exact, samp = cache[key], sampled_check(system)
        decision, reason = decide(exact, samp)
        out.append(
            {
                "verdict": exact.verdict,
                "damping_margin": float(exact.damping_margin),
                "sampled_radius": samp.spectral_radius,
                "decision": decision,
                "reason": reason,
            }
        )
    return out


def run_chunk(
    scenario: str, overrides: Sequence[Sequence[str]], allow_unstable: bool = False, nthread: int = 1
) -> list[dict[str, Any]]:
    """Gate and simulate one chunk of a sweep: the variants ``scenario --set overrides[i]``.

    Variants the gate refuses are simulated only with ``allow_unstable`` (else ``status`` is
    ``"refused"``). Returns one JSON-able dict per variant: ``overrides``, the gate's fields
    (:func:`gate_variants`) and the run's (:meth:`BatchSimulation.run`). A module-level function of
    plain arguments, so that Dask can ship it to a worker.
    """
    systems = [build_system(load_scenario(scenario, list(o))) for o in overrides]
    gates = gate_variants(systems, overrides)
    out = [{"overrides": list(o), **g} for o, g in zip(overrides, gates, strict=True)]
    run = [i for i, g in enumerate(gates) if allow_unstable or g["decision"] != "refuse"]
    if run:
        results = BatchSimulation([systems[i] for i in run], nthread).run()
        for i, r in zip(run, results, strict=True):
            out[i].update(r)
    for rec in out:
        rec.setdefault("status", "refused")
    return out


# ---------------------------------------------------------------------- aggregate
def _negative(rec: dict[str, Any]) -> bool:
    return rec["energy_min"] < -ENERGY_TOL * max(1.0, rec["energy_peak"])


def _stats(vals: Sequence[float]) -> dict[str, float] | None:
    a = np.asarray([v for v in vals if v is not None], dtype=float)
    if not a.size:
        return None
    q = np.quantile(a, [0.0, 0.05, 0.5, 0.95, 1.0])
    return {k: float(v) for k, v in zip(("min", "p05", "median", "p95", "max"), q, strict=True)}


def disagreements(samples: Sequence[dict[str, Any]]) -> list[int]:
    """Samples the gate passes (stable or marginal) that diverged or whose energy went negative."""
    return [
        i
        for i, r in enumerate(samples)
        if r["decision"] != "refuse"
        and r["status"] != "refused"
        and (r["status"] != "completed" or _negative(r))
    ]


def worst_samples(samples: Sequence[dict[str, Any]], count: int = 5) -> list[int]:
    """The simulated samples that diverged (earliest first), then the lowest minimum energies, then
    the largest tracking errors."""
    ran = [i for i, r in enumerate(samples) if r["status"] != "refused"]

    def key(i: int) -> tuple[bool, int, float, float]:
        r = samples[i]
        err = r["max_position_error"]
        return (r["status"] == "completed", r["steps"], r["energy_min"], -(err if err is not None else 0.0))

    return sorted(ran, key=key)[:count]


def aggregate(samples: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts and distributions over the samples (see :func:`run_chunk` for one sample's dict)."""
    ran = [r for r in samples if r["status"] != "refused"]
    neg = sum(_negative(r) for r in ran)
    decisions: dict[str, int] = {}
    for r in samples:
        decisions[r["decision"]] = decisions.get(r["decision"], 0) + 1
    return {
        "samples": len(samples),
        "simulated": len(ran),
        "refused": len(samples) - len(ran),
        "completed": sum(r["status"] == "completed" for r in ran),
        "diverged": sum(r["status"] == "diverged" for r in ran),
        "negative_energy": neg,
        "negative_energy_fraction": neg / len(ran) if ran else None,
        "sampled_bounded": sum(r["sampled_radius"] <= 1 + 1e-9 for r in samples),
        "sampled_bounded_but_diverged": sum(
            r["sampled_radius"] <= 1 + 1e-9 and r["status"] == "diverged" for r in ran
        ),
        "decisions": decisions,
        "energy_min": _stats([r["energy_min"] for r in ran]),
        "energy_final": _stats([r["energy_final"] for r in ran]),
        "max_position_error": _stats([r["max_position_error"] for r in ran]),
    }
