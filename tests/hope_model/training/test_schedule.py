"""The LR schedule is a pure function of the step: warmup, cosine to min_lr, constant SWA rate after."""

from __future__ import annotations

import math

import pytest

from hope_model.training.schedule import LrSchedule, lr_at


def test_cosine_with_warmup_and_swa_phase():
    s = LrSchedule(base_lr=2.5e-4, max_steps=110, warmup_steps=10, min_lr=1e-5, swa_lr=3e-5)
    assert lr_at(0, s) == pytest.approx(2.5e-5)
    assert lr_at(9, s) == pytest.approx(2.5e-4)
    assert lr_at(10, s) == pytest.approx(2.5e-4)
    assert lr_at(60, s) == pytest.approx(1e-5 + 0.5 * (2.5e-4 - 1e-5))  # half way down the cosine
    assert lr_at(35, s) == pytest.approx(1e-5 + 0.5 * (2.5e-4 - 1e-5) * (1 + math.cos(math.pi * 0.25)))
    assert lr_at(109, s) == pytest.approx(1e-5, rel=1e-2)
    assert lr_at(110, s) == lr_at(500, s) == 3e-5
    values = [lr_at(i, s) for i in range(10, 110)]
    assert all(a >= b for a, b in zip(values, values[1:]))  # monotone down after warmup


def test_no_warmup_starts_at_base_lr():
    s = LrSchedule(base_lr=1.0, max_steps=4)
    assert [lr_at(i, s) for i in range(4)] == pytest.approx(
        [1.0, 0.5 + 0.5 * math.cos(math.pi / 4), 0.5, 0.5 + 0.5 * math.cos(3 * math.pi / 4)]
    )
