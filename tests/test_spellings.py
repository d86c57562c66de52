"""One spelling per keyword: ``newton=`` (Newton options), ``arclength=`` (PseudoArclength options).

The old ``options=`` of the continuation entry points still works for this release, with a
DeprecationWarning, and gives the same branch bit for bit; giving both spellings, or a wrong
type, is refused alike everywhere.  ``stability=True`` means Hill's method on every entry point.
"""

import warnings

import numpy as np
import pytest

import hbcore
from hbcore.continuation import Continuation, ContinuationProblem, continuation

C = 0.05
DUFFING = hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: 0.18}},
                        nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
CIRCLE = ContinuationProblem(residual=lambda x, lam: np.array([x[0] ** 2 + lam ** 2 - 1.0]),
                             jacobian=lambda x, lam: np.array([[2.0 * x[0]]]),
                             dlam=lambda x, lam: np.array([2.0 * lam]))
PA = hbcore.PseudoArclength(ds=0.05, ds_max=0.1)


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        return fn(*args, **kw)


def test_the_old_options_keyword_warns_and_gives_the_same_branch():
    new = _quiet(continuation, CIRCLE, [1.0], 0.0, arclength=PA)
    with pytest.warns(DeprecationWarning, match="`options=` is the old spelling of `arclength=`"):
        old = continuation(CIRCLE, [1.0], 0.0, options=PA)
    assert np.array_equal(new.lam, old.lam) and np.array_equal(new.x, old.x)
    # the branch is the unit circle: x² + λ² = 1 at every point, to the corrector's ftol (measured 1.6e-11)
    assert np.max(np.abs(new.x[:, 0] ** 2 + new.lam ** 2 - 1.0)) < 1e-10
    br_new = _quiet(hbcore.continue_response, DUFFING, (0.8, 1.6), hbcore.FourierBasis(5), arclength=PA)
    with pytest.warns(DeprecationWarning):
        br_old = hbcore.continue_response(DUFFING, (0.8, 1.6), hbcore.FourierBasis(5), options=PA)
    assert np.array_equal(br_new.omega, br_old.omega) and np.array_equal(br_new.coefficients, br_old.coefficients)


@pytest.mark.parametrize("call", [
    lambda **kw: continuation(CIRCLE, [1.0], 0.0, **kw),
    lambda **kw: Continuation(CIRCLE, [1.0], 0.0, **kw),
    lambda **kw: hbcore.continue_response(DUFFING, (0.8, 1.6), hbcore.FourierBasis(3), **kw),
    lambda **kw: hbcore.steady_states(DUFFING, np.linspace(0.8, 1.6, 5), hbcore.FourierBasis(3), **kw),
])
def test_both_spellings_or_a_wrong_type_are_refused_alike(call):
    with pytest.raises(hbcore.ArgumentError, match="give `arclength` only"):
        call(arclength=PA, options=PA)
    with pytest.raises(hbcore.ArgumentTypeError, match="`arclength` must be an hbcore.PseudoArclength"):
        call(arclength=hbcore.Newton())


def test_newton_keyword_is_checked_alike():
    lams = np.linspace(-0.5, 0.5, 5)
    for call in (lambda: hbcore.sweep_or_continue(CIRCLE, [1.0], lams, newton=PA),
                 lambda: hbcore.continue_response(DUFFING, (0.8, 1.6), hbcore.FourierBasis(3), newton=PA),
                 lambda: hbcore.frequency_response(DUFFING, lams + 1.0, hbcore.FourierBasis(3), newton=PA)):
        with pytest.raises(hbcore.ArgumentTypeError, match="`newton` must be an hbcore.Newton"):
            call()


def test_continue_response_accepts_stability_true_as_hill():
    basis = hbcore.FourierBasis(5)
    br = hbcore.continue_response(DUFFING, (0.8, 1.6), basis, stability=True)
    hill = hbcore.continue_response(DUFFING, (0.8, 1.6), basis, stability="hill")
    assert np.array_equal(br.multipliers, hill.multipliers)
    # Liouville: the product of the multipliers is exp(-c T) at every point (measured 5.7e-15)
    T = 2 * np.pi / br.omega
    assert np.max(np.abs(np.prod(br.multipliers, axis=1) - np.exp(-C * T))) < 5e-14
    assert hbcore.continue_response(DUFFING, (0.8, 1.6), basis, stability=False).multipliers is None


def test_old_module_paths_import_the_moved_modules_themselves():
    import importlib

    from hbcore import _moved

    for old, new in _moved.MOVED.items():
        module = importlib.import_module(old)
        # the very module object (a monkeypatch through the old path patches the code that runs),
        # with its own name and spec (the alias's spec would make reload and pickle look elsewhere)
        assert module is importlib.import_module(new), old
        assert module.__name__ == new and module.__spec__.name == new, old
    import hbcore.sweep as old_sweep
    from hbcore.analysis import sweep

    assert old_sweep is sweep and hbcore.sweep is sweep
    assert hbcore.analysis.MULTILEVEL_HARMONICS == hbcore.analysis.response.MULTILEVEL_HARMONICS == 128
