"""Bad gains, shapes, delays and authority parameters give a one-line GainError naming the gain."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from controllers.errors import GainError
from controllers.four_channel import four_channel, peb
from controllers.linear import LinearLaw, Term
from controllers.position_position import position_position, position_position_named
from controllers.virtual_environment import TABLE1, virtual_environment
from teleop.errors import UserError

EYE3 = np.eye(3)
PP = dict(Kp_m=EYE3, Kv_m=EYE3, Kp_s=EYE3, Kv_s=EYE3, Kp_1=EYE3, Kv_1=EYE3, Kp_4=EYE3, Kv_4=EYE3)
FC = dict(Kp_m=(1, 1), Kv_m=(1, 1), Kp_s=1, Kv_s=1, Kp_1=1, Kv_1=1, Kp_4m=(1, 1), Kv_4m=(1, 1))

CASES: list[tuple[str, Callable[[], object], str]] = [
    ("nan gain", lambda: peb((5, np.nan, 5), (1, 1, 1), 0.5), "Kp_m2 has a non-finite entry"),
    ("inf gain", lambda: four_channel(0.5, **{**FC, "C_3": np.inf}), "C_3 has a non-finite entry"),
    ("alpha > 1", lambda: peb((1, 1, 1), (1, 1, 1), 1.5), "alpha must be in [0, 1], got 1.5"),
    ("alpha < 0", lambda: four_channel(-0.1, **FC), "alpha must be in [0, 1]"),
    ("alpha nan", lambda: peb((1, 1, 1), (1, 1, 1), np.nan), "alpha must be in [0, 1]"),
    ("gain count", lambda: peb((1, 1), (1, 1, 1), 0.5), "Kp must list 3 gains (Kp_m1, Kp_m2, Kp_s)"),
    ("shape", lambda: position_position(**{**PP, "Kv_4": np.eye(2)}), "Kv_4 must be 3x3, got shape 2x2"),
    (
        "negative delay",
        lambda: peb((1, 1, 1), (1, 1, 1), 0.5, delay=-0.01),
        "delay must be finite and >= 0 s",
    ),
    (
        "cutoff",
        lambda: position_position(**PP, velocity_cutoff=-5.0),
        "velocity_cutoff must be finite and > 0",
    ),
    ("named non-numeric", lambda: position_position_named(k_pmxx="fast"), "k_pmxx must be a number"),
    ("term delay", lambda: Term.static((0,), (0,), kx=[[1.0]], delay=-1.0, name="pd"), "term 'pd': delay"),
    (
        "term gain nan",
        lambda: Term.static((0,), (0,), kv=[[np.nan]], name="pd"),
        "term 'pd': Kv has a non-finite",
    ),
    (
        "term shapes",
        lambda: Term.static((0,), (0,), kx=[[1.0]], kv=[[1.0, 2.0]], name="pd"),
        "share one shape",
    ),
    (
        "term size vs ports",
        lambda: LinearLaw((2,), (Term.static((0,), (0,), kx=[[1.0]], name="pd"),)),
        "term 'pd': D must be 2x6",
    ),
    (
        "term robot",
        lambda: LinearLaw((1,), (Term.static((0,), (3,), kx=[[1.0]], name="pd"),)),
        "term 'pd': robot 3 out of range",
    ),
    (
        "state shapes",
        lambda: Term.state_space((0,), (0,), [[-1.0]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0, 0.0]], name="blk"),
        "term 'blk': B must be 1x3",
    ),
    ("ve mass", lambda: virtual_environment(**{**TABLE1["A"], "M0": (0.4, 0.0, 0.4)}), "M0 must be > 0"),
    ("ve spring", lambda: virtual_environment(**{**TABLE1["A"], "K0": (1.0, -1.0, 1.0)}), "K0 must be >= 0"),
    (
        "ve mesh",
        lambda: virtual_environment(**{**TABLE1["A"], "Kc": np.triu(np.ones((3, 3)), 1)}),
        "Kc must be symmetric",
    ),
    ("dt", lambda: peb((1, 1, 1), (1, 1, 1), 0.5).discretize(0.0), "dt must be finite and > 0"),
]


@pytest.mark.parametrize("label, build, message", CASES, ids=[c[0] for c in CASES])
def test_one_line_gain_error(label: str, build: Callable[[], object], message: str) -> None:
    with pytest.raises(GainError) as info:
        build()
    text = str(info.value)
    assert message in text
    assert "\n" not in text
    assert isinstance(info.value, UserError)


def test_valid_edge_values_are_accepted() -> None:
    peb((0, 0, 0), (0, 0, 0), 0.0)
    peb((1, 1, 1), (1, 1, 1), 1.0, delay=0.0)
    assert peb((1, 1, 1), (1, 1, 1), 0.5, velocity_cutoff=None).velocity_cutoff is None
