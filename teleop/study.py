"""Studies of one design: many variants of a scenario drawn from distributions, run in chunks.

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

Chunks
------
A sweep (:func:`run_sweep`) is split into chunks; each chunk is loaded, gated and simulated in one
batch by :func:`teleop.pipeline.run_variants`, in this process or on Dask ``distributed`` workers
(:func:`dask_client`: an embedded ``LocalCluster`` of single-threaded workers, or a running
scheduler). Chunks stream back as they finish; a chunk that raises is resubmitted up to ``retries``
times, every retry is reported, and a chunk that still fails raises :class:`ChunkFailure` with its
samples listed, never dropped silently. The variants are drawn once, before any chunk runs, so the
result does not depend on the chunking or on the workers.

Results
-------
:func:`aggregate` (counts and distributions), :func:`disagreements` (samples the gate passes that
diverged or lost energy), :func:`worst_samples`, and :func:`sweep_report` (all of it, as ``teleop
batch --json`` writes it).
"""

from __future__ import annotations

import inspect
import shlex
import socket
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from analysis.results import jsonable
from teleop.errors import UserError
from teleop.pipeline import run_variants
from teleop.scenario import Scenario

__all__ = [
    "HUMAN_ARM",
    "ENERGY_TOL",
    "Distribution",
    "parse_vary",
    "default_variation",
    "draw_overrides",
    "rerun_command",
    "ChunkFailure",
    "ChunkFn",
    "run_sweep",
    "dask_client",
    "aggregate",
    "disagreements",
    "worst_samples",
    "sweep_report",
]

ChunkFn = Callable[[str, list[list[str]], bool, int], list[dict[str, Any]]]
"""``(scenario, overrides, allow_unstable, nthread) -> one dict per sample`` (:func:`run_variants`)."""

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


# ---------------------------------------------------------------------- chunks
class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during :func:`run_sweep`: ``samples`` of the chunks that finished, in order."""

    def __init__(self, samples: list[dict[str, Any]], retried: list[str]) -> None:
        super().__init__()
        self.samples, self.retried = samples, retried


class ChunkFailure(RuntimeError):
    """Chunks that still failed after their retries: ``failed`` maps a chunk index to its error."""

    def __init__(self, failed: dict[int, str], retried: list[str]) -> None:
        super().__init__("; ".join(f"chunk {c}: {e}" for c, e in failed.items()))
        self.failed, self.retried = failed, retried


def run_sweep(
    scenario: str,
    overrides: Sequence[Sequence[str]],
    *,
    chunk: int,
    allow_unstable: bool = False,
    nthread: int = 1,
    client: Any = None,
    retries: int = 2,
    progress: Callable[[float], None] | None = None,
    chunk_fn: ChunkFn = run_variants,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Run the variants in chunks, in this process (``client`` None) or on a Dask client.

    Parameters
    ----------
    scenario, overrides
        The base scenario and one override list per sample (:func:`draw_overrides`).
    chunk
        Samples per chunk.
    allow_unstable, nthread
        Passed to ``chunk_fn``.
    client
        A ``distributed.Client``, or ``None`` to run the chunks here, one after the other.
    retries
        How many times a chunk that raises is resubmitted.
    progress
        Called with the number of samples done after every chunk, and in between (a fraction of
        the running chunk's samples added) when the chunks run here and ``chunk_fn`` takes a
        ``progress`` keyword (as :func:`teleop.pipeline.run_variants` does).
    chunk_fn
        The chunk function (default :func:`teleop.pipeline.run_variants`).

    Returns
    -------
    (samples, retried)
        One dict per sample in sample order, and one line per retry.

    Raises
    ------
    ChunkFailure
        A chunk failed ``retries + 1`` times (the other chunks are still completed).
    BatchInterrupted
        Ctrl-C or SIGTERM: carries the samples of the chunks finished so far (``index`` set).
    """
    parts = [[list(o) for o in overrides[i : i + chunk]] for i in range(0, len(overrides), chunk)]
    results: dict[int, list[dict[str, Any]]] = {}
    retried: list[str] = []
    failed: dict[int, str] = {}
    tries = dict.fromkeys(range(len(parts)), 0)
    done = 0

    def finish(c: int, recs: list[dict[str, Any]]) -> None:
        nonlocal done
        for j, rec in enumerate(recs):
            rec["index"] = c * chunk + j
        results[c] = recs
        done += len(recs)
        if progress is not None:
            progress(done)

    inner = progress is not None and "progress" in inspect.signature(chunk_fn).parameters

    def within(c: int, part: list[list[str]]) -> dict[str, Any]:
        """``progress=`` for chunk ``c`` run here: the samples done plus the chunk's fraction."""
        if not inner:
            return {}
        return {"progress": lambda fraction: progress(done + fraction * len(part))}  # type: ignore[misc]

    try:
        if client is None:
            for c, part in enumerate(parts):
                while c not in results and c not in failed:
                    try:
                        finish(c, chunk_fn(scenario, part, allow_unstable, nthread, **within(c, part)))
                    except UserError:
                        raise
                    except Exception as exc:  # noqa: BLE001 - a chunk's failure is reported, not dropped
                        _failed_try(c, exc, tries, retries, retried, failed)
        else:
            from distributed import as_completed

            def submit(c: int) -> Any:
                fut = client.submit(chunk_fn, scenario, parts[c], allow_unstable, nthread, pure=False)
                index[fut.key] = c
                return fut

            index: dict[str, int] = {}
            queue = as_completed([submit(c) for c in range(len(parts))])
            for fut in queue:
                c = index[fut.key]
                if fut.status == "finished":
                    finish(c, fut.result())
                    continue
                exc = fut.exception()
                if isinstance(exc, UserError):
                    raise exc
                if _failed_try(c, exc, tries, retries, retried, failed):
                    queue.add(submit(c))
    except KeyboardInterrupt:
        raise BatchInterrupted([r for c in sorted(results) for r in results[c]], retried) from None
    if failed:
        raise ChunkFailure(failed, retried)
    return [r for c in range(len(parts)) for r in results[c]], retried


def _failed_try(
    c: int,
    exc: BaseException,
    tries: dict[int, int],
    retries: int,
    retried: list[str],
    failed: dict[int, str],
) -> bool:
    """Count a failed try of chunk ``c``; True when it is to be retried."""
    tries[c] += 1
    msg = f"{type(exc).__name__}: {exc}"
    if tries[c] > retries:
        failed[c] = msg
        return False
    retried.append(f"chunk {c} failed ({msg}); retry {tries[c]} of {retries}")
    return True


def _probe(scheduler: str) -> None:
    """Fail at once where nothing listens at a ``tcp://host:port`` scheduler address: Dask's client
    retries a refused connection until its 5 s timeout. Other addresses are left to the client.

    Raises
    ------
    UserError
        The address refuses the connection or does not answer within 5 s.
    """
    parts = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:  # a port that is not a number: the client says what is wrong
        return
    if parts.scheme != "tcp" or not host or port is None:
        return
    try:
        socket.create_connection((host, port), timeout=5.0).close()
    except OSError as exc:
        raise UserError(f"--scheduler: no scheduler at {scheduler} ({type(exc).__name__})") from None


@contextmanager
def dask_client(workers: int = 1, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask ``distributed.Client`` for ``workers`` processes or a running ``scheduler``, closed on exit;
    ``None`` (run the chunks in this process) when neither asks for Dask.

    Raises
    ------
    UserError
        Dask ``distributed`` is not installed.
    """
    if scheduler is None and workers <= 1:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency
        raise UserError("--workers/--scheduler need Dask distributed (pip install distributed)") from None
    cluster = None
    if scheduler is not None:
        _probe(scheduler)
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"--scheduler: no scheduler at {scheduler} ({type(exc).__name__})") from None
    else:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
        )
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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
    """Counts and distributions over the samples (one sample's dict: :func:`teleop.pipeline.run_variants`)."""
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


def sweep_report(
    base: Scenario,
    scenario: str,
    samples: list[dict[str, Any]],
    *,
    worst: int = 5,
    **facts: Any,
) -> dict[str, Any]:
    """Everything about a finished sweep, as ``teleop batch --json`` writes it.

    Every sample gets its ``index`` and the ``command`` that re-runs it alone (:func:`rerun_command`,
    with ``--allow-unstable`` for a sample the gate refuses); then ``aggregate``, ``disagreements``,
    the ``worst`` samples and the samples themselves, after ``scenario`` (the base's name) and
    ``facts`` (seed, distributions, chunking, wall time: whatever the caller records).
    """
    for i, rec in enumerate(samples):
        rec.setdefault("index", i)
        rec["command"] = rerun_command(scenario, rec["overrides"], rec["decision"] == "refuse")
    out = {
        "scenario": base.name,
        **facts,
        "aggregate": aggregate(samples) if samples else None,
        "disagreements": disagreements(samples),
        "worst": [samples[i] for i in worst_samples(samples, worst)],
        "samples": samples,
    }
    return jsonable(out)
