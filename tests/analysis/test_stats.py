import math

import pytest

from movgrasp.analysis.stats import wilson_interval, z_value
from movgrasp.errors import ConfigError


# Newcombe (1998), Statist. Med. 17:857, Table I, method 3 (Wilson score without
# continuity correction), and the 0/10, 5/10, 10/10 cells of a 10-trial Table I.
@pytest.mark.parametrize(
    "successes, trials, low, high",
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
    ],
)
def test_wilson_known_values(successes, trials, low, high):
    got = wilson_interval(successes, trials, 0.95)
    assert got == pytest.approx((low, high), abs=5e-5)


def test_wilson_symmetry_and_bounds():
    for n in (1, 7, 20):
        for s in range(n + 1):
            low, high = wilson_interval(s, n)
            low2, high2 = wilson_interval(n - s, n)
            assert 0.0 <= low <= s / n <= high <= 1.0
            assert low == pytest.approx(1 - high2) and high == pytest.approx(1 - low2)


def test_wilson_wider_at_higher_confidence_and_empty():
    assert wilson_interval(3, 10, 0.99)[0] < wilson_interval(3, 10, 0.95)[0]
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    assert z_value(0.95) == pytest.approx(1.959964, abs=1e-6)


def test_wilson_bad_input():
    with pytest.raises(ValueError):
        wilson_interval(11, 10)
    with pytest.raises(ConfigError, match="report.tables.confidence"):
        wilson_interval(1, 10, 1.5)
