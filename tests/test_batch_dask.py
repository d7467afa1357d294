"""The chunked sweep on Dask ``distributed`` (a ``LocalCluster`` of 2 worker processes) equals the
same sweep run in one process, sample by sample; a chunk that fails on a worker is retried."""

from __future__ import annotations

from pathlib import Path

import pytest

from teleop.pipeline import run_variants
from teleop.scenario import load_scenario
from teleop.study import draw_overrides, run_sweep

distributed = pytest.importorskip("distributed")


def _flaky(flag: str, scenario: str, part: list[list[str]], allow: bool, nthread: int) -> list[dict]:
    """Fails the first time any worker runs it (a file marks that it did), then runs the chunk."""
    mark = Path(flag)
    if not mark.exists():
        mark.write_text("failed once")
        raise RuntimeError("simulated worker failure")
    return run_variants(scenario, part, allow, nthread)


def test_local_cluster_sweep_equals_single_process(tmp_path: Path) -> None:
    import functools

    scn = load_scenario("dual-user-peb")
    sets = [["duration=1.5", *ov] for ov in draw_overrides(scn, [], 6, seed=9)]
    sets[4].append("controller.alpha=0.3")
    alone, _ = run_sweep("dual-user-peb", sets, chunk=6, allow_unstable=True)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        done: list[int] = []
        chunked, retried = run_sweep(
            "dual-user-peb", sets, chunk=2, allow_unstable=True, client=client, progress=done.append
        )
        assert chunked == alone and retried == []
        assert sorted(done) == [2, 4, 6]
        flaky = functools.partial(_flaky, str(tmp_path / "flag"))
        again, retried = run_sweep(
            "dual-user-peb", sets, chunk=3, allow_unstable=True, client=client, chunk_fn=flaky
        )
    assert again == alone
    assert len(retried) == 1 and "RuntimeError: simulated worker failure" in retried[0]
