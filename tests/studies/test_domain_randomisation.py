"""studies/domain_randomisation.py's paired comparison of the two networks' distances over seeds."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[2] / "studies" / "domain_randomisation.py"
_SPEC = importlib.util.spec_from_file_location("domain_randomisation", _PATH)
study = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(study)


def test_the_difference_is_dr_minus_ideal_and_a_tie_counts_as_at_least_as_far():
    ideal = np.array([10.0, 20.0, 30.0, 40.0])
    dr = np.array([12.0, 20.0, 29.0, 44.0])  # differences +2, 0, -1, +4
    summary = study.summarise([0, 1, 2, 3], ideal, dr)
    assert summary["mean_difference"] == pytest.approx(1.25)
    assert summary["dr_at_least_as_far"] == 3
    assert summary["ratio_of_means"] == pytest.approx(105.0 / 100.0)
    sd = np.std([2.0, 0.0, -1.0, 4.0], ddof=1)
    half = 3.182446305284263 * sd / 2.0  # t(0.975, 3 degrees of freedom), sqrt(4)
    assert summary["t_interval"] == pytest.approx([1.25 - half, 1.25 + half])
    assert summary["largest_shortfall_share"] == pytest.approx((half - 1.25) / 25.0)  # ideal mean 25


def test_no_shortfall_is_left_open_when_the_interval_lies_above_zero():
    ideal = np.array([10.0, 20.0, 30.0, 40.0])
    summary = study.summarise([0, 1, 2, 3], ideal, ideal + np.array([3.0, 4.0, 5.0, 4.0]))
    assert summary["t_interval"][0] > 0
    assert summary["largest_shortfall_share"] == 0.0


def test_the_sign_flip_p_is_exact_over_every_pattern():
    ideal = np.full(4, 10.0)
    dr = np.array([11.0, 12.0, 13.0, 14.0])  # only the all-plus and all-minus patterns are as extreme
    summary = study.summarise([0, 1, 2, 3], ideal, dr)
    assert summary["sign_flip_p_two_sided"] == pytest.approx(2 / 16)
    low, high = summary["sign_flip_interval"]
    assert low <= 2.5 <= high
