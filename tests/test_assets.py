"""Every shipped MJCF model: compiles, steps cleanly, declares well-formed ports, ships its variants.

Full models are ``assets/*/*.xml``; include fragments are named ``*.inc.xml`` and skipped. Each model
steps 1 s at its 1 kHz time step under small seeded random controls without any MuJoCo warning and with
a finite state. Each variant a model declares (``variant:NAME``) must be shipped as
``<model name>_<NAME>.xml`` and compile to exactly what :func:`analysis.variants.derive_variant` makes of
the model.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from analysis.ports import model_ports, resolve_ports
from analysis.variants import derive_variant, variants

ASSETS = Path(__file__).resolve().parent.parent / "assets"
MODELS = sorted(p for p in ASSETS.glob("*/*.xml") if not p.name.endswith(".inc.xml"))
VARIANTS = [(path, name) for path in MODELS for name in variants(mujoco.MjSpec.from_file(str(path)))]


def _rel(path: Path) -> str:
    return str(path.relative_to(ASSETS))


def test_assets_found() -> None:
    assert MODELS, f"no full models under {ASSETS}"


@pytest.mark.parametrize("path", MODELS, ids=_rel)
def test_model_steps_without_warnings(path: Path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.opt.timestep == pytest.approx(0.001, abs=0.0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    limited = model.actuator_ctrllimited.astype(bool)
    lo = np.where(limited, model.actuator_ctrlrange[:, 0], -1.0)
    hi = np.where(limited, model.actuator_ctrlrange[:, 1], 1.0)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    rng = np.random.default_rng(0)
    for _ in range(round(1.0 / model.opt.timestep)):
        data.ctrl[:] = mid + 0.05 * half * rng.uniform(-1.0, 1.0, model.nu)
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(1.0)
    warnings = {
        mujoco.mjtWarning(i).name: data.warning[i].number for i in range(int(mujoco.mjtWarning.mjNWARNING))
    }
    assert all(n == 0 for n in warnings.values()), warnings
    for name in ("qpos", "qvel", "qacc", "act", "qfrc_constraint"):
        assert np.all(np.isfinite(getattr(data, name))), name


@pytest.mark.parametrize("path", MODELS, ids=_rel)
def test_ports_name_model_elements(path: Path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    for name, port in model_ports(model).items():
        assert resolve_ports(model, [name]) == (port,)  # targets exist; joints are hinges or slides
        assert port.size >= 1


def _fields(model: mujoco.MjModel) -> dict[str, object]:
    """Every array, number and buffer of a compiled model, and those of its option and statistic."""
    out: dict[str, object] = {}
    for prefix, obj in (("", model), ("opt.", model.opt), ("stat.", model.stat)):
        for attr in dir(obj):
            value = getattr(obj, attr)
            if not attr.startswith("_") and isinstance(value, np.ndarray | int | float | bytes):
                out[prefix + attr] = value
    return out


def _same(a: object, b: object) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


@pytest.mark.parametrize(("path", "variant"), VARIANTS, ids=lambda v: _rel(v) if isinstance(v, Path) else v)
def test_variant_file_is_the_derived_variant(path: Path, variant: str) -> None:
    derived_spec = derive_variant(mujoco.MjSpec.from_file(str(path)), variant)
    shipped = path.parent / f"{derived_spec.modelname}.xml"
    assert shipped.exists(), f"variant {variant!r} of {_rel(path)} is not shipped as {shipped.name}"
    derived = _fields(derived_spec.compile())
    compiled = _fields(mujoco.MjModel.from_xml_path(str(shipped)))
    assert derived.keys() == compiled.keys()
    assert len(derived) > 300
    different = [k for k in derived if not _same(derived[k], compiled[k])]
    assert not different, different
