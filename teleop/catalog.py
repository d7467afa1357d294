"""The bundled scenario files: where they live and what each one says it is.

Kept free of numpy and of the scenario schema so that ``teleop list`` starts in a few tens of
milliseconds; :mod:`teleop.scenario` loads and validates the files themselves.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from teleop.errors import UserError

__all__ = ["ASSETS", "SCENARIOS", "SAMPLED_FIXES", "read_toml", "list_scenarios"]

SAMPLED_FIXES: dict[str, tuple[str, ...]] = {
    # the rate: Kv dt / J > 2 on the Phantom yaw once the hand's inertia is gone (the bisection of the
    # sampled test puts the boundary near dt = 0.63 ms; 2 kHz passes)
    "dual-user-experiment": ("dt=0.0005",),
    # local damping (the continuous margin is -9.29 N s/m; the sampled test needs 9.33)
    "dual-user-peb-b": ("controller.Bd=[9.5,9.5,9.5]",),
    # coupling damping: the explicit 1 kHz spring of the lossless mesh leaks energy in
    "triple-user-ve": ("controller.bm=[0.025,0.025,0.025]",),
    "triple-user-ve-b": ("controller.bm=[0.01,0.01,0.01]",),
    # paper 002's slave x-z coupling removed (ERRATA 002): marginal, as in continuous time
    "two-handed-3dof": (
        "controller.Kp_s=[[200.0,0.0,0.0],[0.0,150.0,15.0],[0.0,15.0,125.0]]",
        "controller.Kv_s=[[40.0,0.0,0.0],[0.0,30.0,5.0],[0.0,5.0,25.0]]",
    ),
    # and k_pmyz back to 30 (300 makes Kp_m indefinite: a real unstable mode at any rate)
    "two-handed-3dof-b": (
        "controller.Kp_s=[[200.0,0.0,0.0],[0.0,150.0,15.0],[0.0,15.0,125.0]]",
        "controller.Kv_s=[[40.0,0.0,0.0],[0.0,30.0,5.0],[0.0,5.0,25.0]]",
        "controller.Kp_m=[[400.0,0.0,0.0],[0.0,300.0,30.0],[0.0,30.0,250.0]]",
    ),
}
"""For each bundled scenario the ``sampled`` gate refuses: the smallest change found (damping or rate)
that makes it sampled-stable (or marginal), as ``--set`` lines (tested to pass ``teleop check``)."""


def _assets() -> Path:
    """The bundled assets: ``teleop/assets`` once installed (package data), else ``assets/`` at the top
    of the checkout (where the repository keeps them)."""
    here = Path(__file__).resolve().parent
    installed = here / "assets"
    return installed if installed.is_dir() else here.parent / "assets"


ASSETS = _assets()
SCENARIOS = ASSETS / "scenarios"


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; an unreadable or malformed file is a one-line :class:`UserError`."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not a TOML file (not UTF-8 text at byte {exc.start})") from None
    except RecursionError:
        raise UserError(f"{path}: invalid TOML: arrays or tables nested too deeply") from None
    except OSError as exc:
        raise UserError(f"{path}: {exc.strerror or exc}") from None


def list_scenarios() -> list[tuple[str, str]]:
    """The bundled scenarios as ``(name, description)`` pairs, sorted by name.

    Raises
    ------
    teleop.errors.UserError
        When there are none (an installation without its assets).
    """
    out = []
    for f in sorted(SCENARIOS.glob("*.toml")):
        d = read_toml(f).get("description", "")
        out.append((f.stem, d if isinstance(d, str) else ""))
    if not out:
        raise UserError(f"no bundled scenarios in {SCENARIOS}: the installation is incomplete (reinstall it)")
    return out
