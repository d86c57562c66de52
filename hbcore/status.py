"""Layer: results.  One status type for every result: :class:`Status`.

A solve, a point of a curve, a whole curve, a branch and a map all say how they ended with a
member of the same enum, so that one comparison reads the same everywhere::

    sol.status == Status.CONVERGED           # one harmonic-balance solve
    fr.point_status == Status.MAX_ITER       # per point of any curve: an object array of Status
    br.curve_status is Status.PARTIAL        # a whole curve: did we get all of it?

``Status`` is a ``str`` enum whose values are the upper-case names, and it compares equal to
its name in any case (``Status.FINISHED == 'finished' == 'FINISHED'``): the spellings results
used before there was one type (``'CONVERGED'``, ``'PARTIAL'``, the continuation's lower-case
``'finished'``/``'failed'``) keep working in comparisons.  (Hashing follows the upper-case
value, so a *set or dict of lower-case strings* does not find a member: compare with ``==``.)

Members, by what they describe:

* how one solve ended: ``CONVERGED`` and Newton's reasons for stopping (``MAX_ITER``,
  ``STAGNATED``, ``SINGULAR``, ``NONFINITE``, ``LINE_SEARCH``, ``STALLED``: :class:`hbcore.NewtonStatus`),
  ``NOT_RUN``; outcomes particular to one solver: ``EQUILIBRIUM`` and ``NEGATIVE_FREQUENCY``
  (:func:`hbcore.limit_cycle`), ``STUCK_CONTINUUM``, ``ZENO`` and ``BUDGET`` (:func:`hbcore.refine`),
  ``PERIODIC``, ``UNSTABLE``, ``MAX_PERIODS`` and ``MAX_TIME`` (:func:`hbcore.simulate`), ``EQUAL_FREQUENCIES``
  (:func:`hbcore.quasiperiodic_response`), ``TOLERANCE_NOT_MET`` (:func:`hbcore.solve_adaptive`);
* how an error estimate ended (:class:`hbcore.ErrorEstimate`): ``OK``, ``COARSE_FAILED``,
  ``TOO_FEW_HARMONICS``;
* how a whole curve ended (``curve_status`` of every curve): ``CONVERGED`` (every point),
  ``PARTIAL`` (some points, or a continuation that stopped early), ``FAILED`` (none);
* the state of a continuation (``Branch.status``, :class:`hbcore.ContinuationStatus` is this
  enum): ``RUNNING``, ``FINISHED``, ``FAILED``.

The two kinds are spelt out: :data:`PointStatus` (how one solve or point ended) and
:data:`CurveStatus` (how a curve or run ended); their members are the ``Status`` members above.

``status`` has one meaning on every result: **how the whole computation ended**.  A solve: its
outcome.  A continuation (``Branch``, ``ResponseBranch``, ``SteadyStates``): ``FINISHED`` or
``FAILED`` (``curve_status`` then says whether the requested curve is whole: ``PARTIAL`` when
the run stopped early).  A sweep or a map (``FrequencyResponse``, ``TorusResponse``,
``ResponseMap``): ``CONVERGED``, ``PARTIAL`` or ``FAILED``, equal to ``curve_status``; on a
sweep the value is a :class:`SweepStatus`, which also indexes and iterates per point as the
tuple it was before (existing code keeps working).  Per point, on every curve:
``point_status``.
"""

import enum
from dataclasses import dataclass

__all__ = ["Status", "SweepStatus", "PointStatus", "CurveStatus", "Outcome", "NOT_AN_ANSWER", "iterate",
           "hold_iterate"]


class Status(str, enum.Enum):
    """How a solve, a point, a curve, a branch or a map ended (one enum for every result).

    Compares equal to its name in any case (``Status.FAILED == 'failed'``); ``Status.of(x)``
    converts a name, a :class:`~hbcore.NewtonStatus` or a ``Status``.  ``ok`` says whether the
    result is an answer (the measures of a point are NaN exactly where it is not).
    """

    # every hbcore.NewtonStatus name must be here (Solution converts it; tests/test_curves.py checks)
    CONVERGED = "CONVERGED"
    MAX_ITER = "MAX_ITER"
    STAGNATED = "STAGNATED"
    SINGULAR = "SINGULAR"
    NONFINITE = "NONFINITE"
    LINE_SEARCH = "LINE_SEARCH"
    STALLED = "STALLED"
    NOT_RUN = "NOT_RUN"
    EQUILIBRIUM = "EQUILIBRIUM"
    NEGATIVE_FREQUENCY = "NEGATIVE_FREQUENCY"
    STUCK_CONTINUUM = "STUCK_CONTINUUM"
    ZENO = "ZENO"
    PERIODIC = "PERIODIC"
    UNSTABLE = "UNSTABLE"
    MAX_PERIODS = "MAX_PERIODS"
    MAX_TIME = "MAX_TIME"
    BUDGET = "BUDGET"
    EQUAL_FREQUENCIES = "EQUAL_FREQUENCIES"
    TOLERANCE_NOT_MET = "TOLERANCE_NOT_MET"
    OK = "OK"
    COARSE_FAILED = "COARSE_FAILED"
    TOO_FEW_HARMONICS = "TOO_FEW_HARMONICS"
    PARTIAL = "PARTIAL"
    FAILED = "FAILED"
    RUNNING = "RUNNING"
    FINISHED = "FINISHED"

    @classmethod
    def _missing_(cls, value):
        if isinstance(value, str):
            member = cls.__members__.get(value.upper())
            if member is not None:
                return member
        return None

    @classmethod
    def of(cls, value):
        """``value`` as a :class:`Status`: a member, its name in any case, or an enum member
        with that name (:class:`~hbcore.NewtonStatus`).

        Raises
        ------
        ValueError
            For anything else, naming the value and the allowed names.
        """
        if isinstance(value, cls):
            return value
        if isinstance(value, SweepStatus):  # a sweep's status: the sweep's
            return value.curve
        name = value.name if isinstance(value, enum.Enum) else value
        if isinstance(name, str):
            member = cls.__members__.get(name.upper())
            if member is not None:
                return member
        raise ValueError(f"`status` must be one of {', '.join(cls.__members__)} (any case), got {value!r}.")

    @property
    def ok(self):
        """``True`` when the result is an answer: converged (also a stuck continuum, a periodic
        orbit, a point that missed only the accuracy target), a finished curve, an estimate formed."""
        return self in _OK

    def __eq__(self, other):
        if isinstance(other, Status):
            return self is other
        if isinstance(other, str):
            return self.value == other.upper()
        return NotImplemented

    def __ne__(self, other):
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __hash__(self):
        return hash(self._value_)  # (the value itself: .value is a Python-level enum property)

    def __str__(self):
        return self.value

    def __format__(self, spec):
        return format(self.value, spec)

    def __repr__(self):
        return f"<Status.{self.name}>"


_OK = frozenset({Status.CONVERGED, Status.STUCK_CONTINUUM, Status.PERIODIC, Status.TOLERANCE_NOT_MET,
                 Status.FINISHED, Status.OK})


class SweepStatus(tuple):
    """The ``status`` of a sweep: how the whole sweep ended, readable per point as before.

    It compares, prints and converts as the sweep's :class:`Status` (``CONVERGED`` every point,
    ``PARTIAL``, ``FAILED`` none: the same as ``curve_status``): ``fr.status == 'PARTIAL'``,
    ``str(fr.status)``, ``fr.status.ok``, ``Status.of(fr.status)``; and it indexes, iterates and
    has ``len`` as the tuple of per-point statuses it was before there was one meaning:
    ``fr.status[i]``, ``set(fr.status)``, ``'MAX_ITER' in fr.status`` (membership is per point).
    ``point_status`` is the per-point array on every curve.  Equality with a tuple compares the
    points; ``hash`` is the tuple's.  Immutable: the sweep's status is computed once, here.
    """

    def __new__(cls, statuses=()):
        self = super().__new__(cls, tuple(Status.of(s) for s in statuses))
        # every comparison, str() and .ok read it: derive it once (the points never change);
        # (s in _OK is Status.ok without its property call, once a point of a sweep)
        converged = Status.CONVERGED
        self.__dict__["_curve"] = curve_status([s in _OK for s in self], converged=[s is converged for s in self])
        return self

    def __setattr__(self, name, value):
        raise AttributeError(f"SweepStatus is immutable (cannot set {name!r})")

    def __delattr__(self, name):
        raise AttributeError(f"SweepStatus is immutable (cannot delete {name!r})")

    def __reduce__(self):
        # rebuilt from the points (the cached curve status is derived, not state)
        return (SweepStatus, (tuple(self),))

    @property
    def curve(self):
        """The sweep's :class:`Status` (``CONVERGED``, ``PARTIAL`` or ``FAILED``)."""
        return self._curve

    @property
    def ok(self):
        """``curve.ok``: the sweep has every point (``CONVERGED``)."""
        return self.curve.ok

    @property
    def name(self):
        return self.curve.name

    @property
    def value(self):
        return self.curve.value

    def __eq__(self, other):
        if isinstance(other, str):  # a Status or a name: the sweep's
            return self.curve == other
        return tuple.__eq__(self, other)

    def __ne__(self, other):
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    __hash__ = tuple.__hash__

    def __str__(self):
        return self.curve.value

    def __format__(self, spec):
        return format(self.curve.value, spec)

    def __repr__(self):
        counts = {}
        for s in self:
            counts[s.name] = counts.get(s.name, 0) + 1
        parts = ", ".join(f"{n} {k}" for k, n in counts.items())
        return f"<SweepStatus.{self.curve.name} of {len(self)} points: {parts or 'none'}>"


class StatusKind:
    """The members of :class:`Status` that describe one kind of thing: a point, or a curve.

    ``PointStatus`` holds how one solve (one point of any curve) can end; ``CurveStatus`` how a
    whole curve or run can end.  Their members *are* :class:`Status` members
    (``PointStatus.CONVERGED is Status.CONVERGED``), so every comparison of today keeps working;
    what the kind adds is the vocabulary: ``PointStatus.of(x)`` refuses a curve's state,
    ``x in CurveStatus`` asks whether ``x`` is one, iteration lists the members.
    """

    def __init__(self, name, members, doc):
        self.__name__ = name
        self.__doc__ = doc
        self._members = tuple(members)

    def __getattr__(self, name):
        member = Status.__members__.get(name)
        if member is not None and member in self._members:
            return member
        raise AttributeError(f"{self.__name__} has no member {name!r} (members: {', '.join(m.name for m in self)})")

    def __iter__(self):
        return iter(self._members)

    def __len__(self):
        return len(self._members)

    def __contains__(self, value):
        try:
            return Status.of(value) in self._members
        except ValueError:
            return False

    def of(self, value):
        """``value`` as a member of this kind (see :meth:`Status.of`), or ``ValueError`` naming it."""
        member = Status.of(value)
        if member not in self._members:
            raise ValueError(f"`status` must be a {self.__name__} ({', '.join(m.name for m in self)}), got {value!r}.")
        return member

    def __repr__(self):
        return f"<{self.__name__}: {', '.join(m.name for m in self)}>"


#: How one solve, one point of a curve, ended.
PointStatus = StatusKind("PointStatus", [
    Status.CONVERGED, Status.MAX_ITER, Status.STAGNATED, Status.SINGULAR, Status.NONFINITE,
    Status.LINE_SEARCH, Status.STALLED, Status.NOT_RUN, Status.EQUILIBRIUM, Status.NEGATIVE_FREQUENCY,
    Status.STUCK_CONTINUUM, Status.ZENO, Status.PERIODIC, Status.UNSTABLE, Status.MAX_PERIODS,
    Status.MAX_TIME, Status.BUDGET, Status.EQUAL_FREQUENCIES, Status.TOLERANCE_NOT_MET, Status.OK,
    Status.COARSE_FAILED, Status.TOO_FEW_HARMONICS, Status.FAILED,
], "How one solve or one point of a curve ended (a kind of :class:`Status`).")

#: How a whole curve, branch, map or run ended.
CurveStatus = StatusKind("CurveStatus", [
    Status.CONVERGED, Status.PARTIAL, Status.FAILED, Status.RUNNING, Status.FINISHED,
], "How a whole curve, branch, map or run ended (a kind of :class:`Status`).")


def curve_status(point_ok, *, converged=None, stopped_early=False):
    """The ``curve_status`` of a curve from its per-point flags: ``CONVERGED`` (every point
    converged and the run was not cut short), ``FAILED`` (no point is an answer), else
    ``PARTIAL``.  ``converged`` defaults to ``point_ok`` (they differ where a point is an answer
    that missed a target, ``TOLERANCE_NOT_MET``)."""
    point_ok = [bool(f) for f in point_ok]
    converged = point_ok if converged is None else [bool(f) for f in converged]
    if not any(point_ok):
        return Status.FAILED
    return Status.CONVERGED if all(converged) and not stopped_early else Status.PARTIAL


def point_array(statuses, shape=None):
    """Per-point statuses as a read-only object ndarray of :class:`Status` (``shape`` optional)."""
    import numpy as np

    flat = [Status.of(s) for s in statuses]
    arr = np.empty(len(flat), dtype=object)
    arr[:] = flat
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


def store_status(result):
    """Store a frozen result's ``status`` as a :class:`Status` (from a name in any case or a
    NewtonStatus): the ``__post_init__`` step every result with a ``status`` field shares."""
    object.__setattr__(result, "status", Status.of(result.status))


@dataclass(frozen=True, kw_only=True)
class Outcome:
    """How a computation ended, keyword-only after a result's own fields: its ``status`` (stored
    as a :class:`Status`, :func:`store_status`), ``message`` and wall ``time`` (one definition for
    the results of the accuracy, steady-state and linear-response analyses).

    Attributes
    ----------
    status : Status
        A name in any case or a member.
    message : str
        What happened, in words.
    time : float
        Wall time (s).
    """

    status: Status
    message: str = ""
    time: float = 0.0

    def __post_init__(self):
        store_status(self)


#: What a result that is not an answer says in its repr, after its status.
NOT_AN_ANSWER = "not an answer: every measure is NaN; the raw iterate is `last_iterate`"


def iterate(result):
    """The coefficients a result ended with: ``coefficients`` of an answer, else ``last_iterate``
    (a start for another solve; never to be measured)."""
    return result.coefficients if result.last_iterate is None else result.last_iterate


def hold_iterate(result, answer):
    """Keep the coefficients of a result that is not an answer only as ``last_iterate``.

    A solve that did not converge has no state to measure: its ``coefficients`` become NaN (so
    every measure derived from them is NaN, as at a failed point of a sweep) and the iterate it
    stopped at moves to ``last_iterate``, a name that says what it is.  Idempotent (``replace``
    of a held result keeps both).
    """
    if answer:
        return
    import numpy as np

    coef = np.asarray(result.coefficients, dtype=float)
    if result.last_iterate is None:
        object.__setattr__(result, "last_iterate", coef)
    object.__setattr__(result, "coefficients", np.full(coef.shape, np.nan))
