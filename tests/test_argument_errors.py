"""Bad input to the public entry points: an ``hbcore`` error naming the argument, the value and what is allowed.

Each case below was accepted silently (a truthy string taken as a flag, ``progress='yes'``
drawing a bar, an executor string ignored), failed deep inside (``'int' object is not
callable``), or named the wrong argument, before the boundary checks of ``hbcore._validate``
(``flag``, ``progress``, ``optional_callable``, ``executor``) were applied to it.
"""

import numpy as np
import pytest

import hbcore

LINEAR = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}})
BASIS = hbcore.FourierBasis(1)
OMEGAS = np.array([0.8, 0.9])


def _solution():
    return hbcore.solve(LINEAR, 0.8, BASIS)


def _row(c):
    return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 1.0}})


CASES = [
    ("Newton line_search", lambda: hbcore.Newton(line_search="no"),
     hbcore.ArgumentTypeError, r"`line_search` must be True or False, got 'no'"),
    ("Newton accept_uphill", lambda: hbcore.Newton(accept_uphill=0),
     hbcore.ArgumentTypeError, r"`accept_uphill` must be True or False, got 0"),
    ("solve condense", lambda: hbcore.solve(LINEAR, 0.8, BASIS, condense="yes"),
     hbcore.ArgumentTypeError, r"`condense` must be True or False, got 'yes'"),
    ("solve throw", lambda: hbcore.solve(LINEAR, 0.8, BASIS, throw="no"),
     hbcore.ArgumentTypeError, r"`throw` must be True or False, got 'no'"),
    ("frequency_response throw", lambda: hbcore.frequency_response(LINEAR, OMEGAS, BASIS, throw=1),
     hbcore.ArgumentTypeError, r"`throw` must be True or False, got 1"),
    ("frequency_response condense", lambda: hbcore.frequency_response(LINEAR, OMEGAS, BASIS, condense="no"),
     hbcore.ArgumentTypeError, r"`condense` must be True or False, got 'no'"),
    ("frequency_response progress", lambda: hbcore.frequency_response(LINEAR, OMEGAS, BASIS, progress="yes"),
     hbcore.ArgumentTypeError, r"`progress` must be True, False, None, 'log' or a callable progress\(done, total\), got 'yes'"),
    ("frequency_response callback", lambda: hbcore.frequency_response(LINEAR, OMEGAS, BASIS, callback=3),
     hbcore.ArgumentTypeError, r"`callback` must be None or a callable callback\(i, solution\), got 3"),
    ("continue_response throw", lambda: hbcore.continue_response(LINEAR, (0.8, 0.9), BASIS, throw="no"),
     hbcore.ArgumentTypeError, r"`throw` must be True or False, got 'no'"),
    ("continue_response callback", lambda: hbcore.continue_response(LINEAR, (0.8, 0.9), BASIS, callback="print"),
     hbcore.ArgumentTypeError, r"`callback` must be None or a callable callback\(index, x, lam\).*got 'print'"),
    # the type of `parameter` is checked before the `omega` it would require (it said "`omega` is required")
    ("continue_response parameter", lambda: hbcore.continue_response(LINEAR, (0.8, 0.9), BASIS, parameter=3),
     TypeError, r"`parameter` must be a name or a callable λ -> System, got 3"),
    ("steady_states progress", lambda: hbcore.steady_states(LINEAR, OMEGAS, BASIS, progress="on"),
     hbcore.ArgumentTypeError, r"`progress` must be True, False, None, 'log' or a callable .*got 'on'"),
    ("response_map progress", lambda: hbcore.response_map(_row, [0.1], OMEGAS, BASIS, progress=[1]),
     hbcore.ArgumentTypeError, r"`progress` must be True, False, None, 'log' or a callable .*got \[1\]"),
    ("refine executor", lambda: hbcore.refine(_solution(), executor="threads"),
     hbcore.ArgumentTypeError, r"`executor` must be None or a concurrent.futures.Executor .*got 'threads'"),
    ("FourierBasis auto_samples", lambda: hbcore.FourierBasis(5, auto_samples="yes"),
     hbcore.ArgumentTypeError, r"`auto_samples` must be True or False, got 'yes'"),
    ("estimate_error solution", lambda: hbcore.estimate_error(3),
     hbcore.ArgumentTypeError, r"`solution` must be an hbcore.Solution .*got int"),
    ("estimate_errors response", lambda: hbcore.estimate_errors(_solution()),
     hbcore.ArgumentTypeError, r"`response` must be an hbcore.FrequencyResponse .*got Solution"),
    ("simulate monodromy", lambda: hbcore.simulate(LINEAR, 0.8, monodromy="yes"),
     hbcore.ArgumentTypeError, r"`monodromy` must be True or False, got 'yes'"),
    # floquet's argument is `method` (it said "`stability` must be one of ...")
    ("floquet method", lambda: hbcore.floquet(_solution().problem, _solution().coefficients, 0.8, method="exact"),
     ValueError, r"`method` must be one of \['hill', 'monodromy', 'saltation'\] or a StabilityMethod .*got 'exact'"),
]


@pytest.mark.parametrize("call, error, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_argument_is_named_with_its_value_and_what_is_allowed(call, error, message):
    with pytest.raises(error, match=message):
        call()


def test_the_flags_still_take_numpy_bools_and_the_switches_their_documented_values():
    sol = hbcore.solve(LINEAR, 0.8, BASIS, throw=np.False_, condense=np.bool_(False))
    assert sol.success and abs(sol.rms - 1 / np.sqrt(2) / abs(complex(1 - 0.64, 0.08))) < 1e-12
    seen = []
    fr = hbcore.frequency_response(LINEAR, OMEGAS, BASIS, progress=lambda done, total: seen.append((done, total)),
                                   callback=None, throw=True)
    assert fr.success and seen[-1] == (2, 2)
    assert hbcore.FourierBasis(5, n_samples=64, auto_samples=True).auto_samples is True
