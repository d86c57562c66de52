"""The one steppable march (hbcore.continuation.march.March) every grid sweep is a policy of.

Checked on a policy whose answers are known in closed form (x = √λ by Newton), so the history,
the secant prediction, the jumps of ``resume_at``/``stop`` and the records are numbers that could
be wrong.
"""

import numpy as np
import pytest

from hbcore.continuation.march import March, PointRecord


class Root:
    """Solve x² = λ by Newton from the march's secant, else its last point, else 1."""

    def __init__(self, jump=None, stop_at=None):
        self.guesses, self.jump, self.stop_at = [], jump or {}, stop_at

    def solve(self, march, i, lam):
        x = march.secant(lam)
        x = x if x is not None else (march.last[1] if march.history else np.array([1.0]))
        self.guesses.append(float(x[0]))
        n = 0
        while abs(x[0] ** 2 - lam) > 1e-15 * lam and n < 50:
            x = x - (x ** 2 - lam) / (2 * x)
            n += 1
        march.accept(lam, x)
        if i in self.jump:
            march.resume_at(self.jump[i])
        if i == self.stop_at:
            march.stop()
        return PointRecord(value=lam, x=x, success=True, n_iter=n)


def test_march_walks_the_values_with_the_secant_through_the_last_two_points():
    values = np.array([1.0, 2.0, 3.0, 4.0])
    policy = Root()
    march = March(values, policy)
    assert not march.done and march.index == 0
    records = march.run()
    assert march.done and [r.value for r in records] == list(values)
    np.testing.assert_allclose([r.x[0] for r in records], np.sqrt(values), rtol=1e-15)
    # guesses: 1 (cold), √1 (last point), then the secant 2√2 − 1 and 2√3 − √2
    np.testing.assert_allclose(policy.guesses, [1.0, 1.0, 2 * np.sqrt(2) - 1, 2 * np.sqrt(3) - np.sqrt(2)],
                               rtol=1e-15)
    assert [h[0] for h in march.history] == [3.0, 4.0]  # two points kept
    assert all(r.time >= 0.0 for r in records)
    with pytest.raises(RuntimeError, match="done"):
        march.step()


def test_a_policy_can_skip_values_go_back_and_stop_the_march():
    values = np.arange(1.0, 8.0)
    seen = []
    march = March(values, Root(jump={1: 4, 4: 2}, stop_at=3), callback=lambda i, r: seen.append(i))
    march.run()
    # 0, 1 -> jump to 4, 4 -> back to 2, 2, 3 -> stop
    assert seen == [0, 1, 4, 2, 3] and march.done
    assert [r.value for r in march.records] == [1.0, 2.0, 5.0, 3.0, 4.0]


def test_history_can_be_kept_short_or_forgotten():
    march = March([1.0, 2.0], Root(), history=0)
    march.run()
    assert march.history == [] and march.secant(3.0) is None and march.last == (None, None)
    march = March([1.0, 4.0, 9.0], Root())
    march.step()
    march.step()
    march.forget()
    assert march.history == [] and march.secant(9.0) is None
