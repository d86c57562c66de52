"""Layer: orbit.  The forced variational equation of an exact orbit, closed by the Floquet–Bloch condition.

Along an exact (event-driven) periodic orbit ``y*(τ)`` of period ``T`` (:func:`hbcore.refine`,
:class:`~hbcore.PeriodicOrbit`), a small force ``ε Re(g e^{iΩ_p τ})`` on the DOFs perturbs the
state by ``ε Re δy(τ)`` with

    δy' = A_m(τ) δy + b_m e^{iΩ_p τ},     b_m = (0, P_m M⁻¹ g, 0)

between events (``A_m`` the variational matrix of the mode ``m`` the orbit is in, ``P_m`` its
stick projector: a sticking contact takes up the probe force along its direction) and
``δy⁺ = S δy⁻`` at every event, ``S`` the saltation matrix of the unforced flow.  The probe
moves an event time only by ``O(ε)`` and the fields by ``O(ε)``, so it changes the jumps at
second order: at a ``v = 0`` switch the event-time shift is ``−nᵀδy/(nᵀF⁻)`` as without probe;
at a stick exit the field is continuous (``S = I``) whatever the exit time.

The steady response is ``δy(τ) = e^{iΩ_p τ} p(τ)`` with ``p`` ``T``-periodic, i.e.
``δy(T) = e^{iΩ_p T} δy(0)``.  With ``δy(τ) = Φ(τ) δy(0) + ψ(τ)`` (``Φ`` the monodromy matrix
with saltation, ``ψ`` the forced solution from ``ψ(0) = 0``)

    δy(0) = (e^{iΩ_p T} I − Φ(T))⁻¹ ψ(T),

singular exactly when ``e^{iΩ_p T}`` is a Floquet multiplier.  ``Φ`` and ``ψ`` are integrated
segment by segment of the recorded orbit (:meth:`~hbcore.orbit.flow.PeriodFlow.run` with
``record=True``: its segments, modes and saltation matrices) by the fourth-order commutator-free
Magnus method at the Gauss points, on the state augmented by the probe ``e^{iΩ_pτ}`` so that
each step's exponential carries the forcing exactly.  The
harmonics of ``p``, ``P_n = (1/T)∫ e^{−i(Ω_p + nω)τ} δq(τ) dτ`` (``ω = 2π/T``), are the
trapezoidal rule on every segment with its Euler–Maclaurin end correction (``δq'`` is the
velocity part of ``δy``): fourth order, the integrand being smooth within a segment.
"""

import math

import numpy as np

from .flow import PeriodFlow, expm_batch

__all__ = ["bloch_response"]

#: Float budget of one batch: augmented step exponentials (steps × probes × (dim + 2)²), and the
#: forced solutions kept at the nodes (nodes × dim × probes) of one chunk of probes.
_BATCH_FLOATS = 2_000_000

_GAUSS = np.array([0.5 - math.sqrt(3) / 6, 0.5 + math.sqrt(3) / 6])


def bloch_response(orbit, force, probe_omegas, n_harmonics, *, n_steps=None):
    """Harmonics of the periodic factor of the response of an exact orbit to ``force e^{iΩ_pτ}``.

    Parameters
    ----------
    orbit : PeriodicOrbit
        An exact orbit (``refine(...).orbit``).
    force : ndarray, shape (n_dof,)
        Direction ``g`` of the probe force on the DOFs.
    probe_omegas : ndarray, shape (P,)
        Probe frequencies ``Ω_p`` (none a multiple of ``2π/T``: the caller checks).
    n_harmonics : int
        ``H``: the harmonics ``n = −H..H`` of ``p`` returned.
    n_steps : int, optional
        Magnus steps per period (split at the orbit's events); default ``max(1024, 64·H,
        64·Ω_p,max·T/2π)``.

    Returns
    -------
    spectra : ndarray of complex, shape (P, n_dof, 2H + 1)
        ``P_n`` of every DOF, harmonic ``n`` at index ``H + n``.
    work : dict
        ``n_steps`` (Magnus steps taken), ``n_fev`` (evaluations of ``A(τ)`` and of the orbit's
        right-hand side in its re-run), ``monodromy_gap`` (``max|Φ(T) − Φ_flow(T)|``: this
        integration against the orbit's own monodromy matrix).
    """
    flow = PeriodFlow(orbit.flow.h, rtol=orbit.flow.rtol, atol=orbit.flow.atol, max_events=orbit.flow.max_events)
    rec = flow.run(orbit.state0, record=True, locked=bool(orbit.fully_stuck))
    h = flow.h
    T, dim, n = h.period, h.dim, h.n
    probes = np.asarray(probe_omegas, dtype=float)
    H = int(n_harmonics)
    if n_steps is None:
        n_steps = max(1024, 64 * H, int(math.ceil(64 * float(np.max(np.abs(probes))) * T / (2 * math.pi))))
    pieces, Phi, n_eval = _pieces(h, rec, force, T / n_steps)
    n_nodes = sum(pc["t"].size for pc in pieces)
    spectra = np.empty((probes.size, n, 2 * H + 1), dtype=complex)
    chunk = max(1, _BATCH_FLOATS // max(1, n_nodes * dim))  # ψ at every node of a chunk of probes
    for lo in range(0, probes.size, chunk):
        spectra[lo:lo + chunk] = _chunk(pieces, rec, Phi, probes[lo:lo + chunk], n, H, T)
    gap = float(np.max(np.abs(Phi - rec["Phi"]))) if rec["Phi"] is not None else float("nan")
    return spectra, {"n_steps": n_nodes - len(pieces), "n_fev": flow.n_fev + n_eval, "monodromy_gap": gap}


def _pieces(h, rec, force, step):
    """The probe-independent part, segment by segment of the recorded orbit: nodes ``t``, step
    ``hk``, Magnus exponents ``X`` and exponentials ``E``, forcing ``β``, the saltations ``S``
    applied before the segment, and ``Φ`` at the nodes (pre-jump at a segment's end).

    Returns ``(pieces, Φ(T), evaluations of A)``; the saltations after the last segment are in
    the last piece's ``after``."""
    T, dim = h.period, h.dim
    jumps = {}
    for k, S in rec["jumps"]:
        jumps.setdefault(k, []).append(S)
    Phi = np.eye(dim)
    pieces, pending, n_eval = [], [], 0
    saved = h.piece
    try:
        for k, seg in enumerate(rec["segments"]):
            for S in jumps.get(k, ()):
                Phi = S @ Phi
                pending.append(S)
            L = seg.t1 - seg.t0
            if L <= 1e-14 * T:
                continue
            m = max(1, int(math.ceil(L / step)))
            hk = L / m
            t = seg.t0 + hk * np.arange(m + 1)
            h.piece = (seg.t0, seg.t1)
            tg = (t[:-1, None] + _GAUSS * hk).ravel()
            if h.linear_modes:  # A is constant in a mode (linear M, C, K; branches ±F(τ))
                A = np.broadcast_to(h.mode_data(seg.modes)["A_lin"], (tg.size, dim, dim))
            else:
                ys = np.asarray(seg.sol(tg))[:dim]
                A = np.stack([h.evaluate(float(tt), ys[:, i], seg.modes, jac=True)[2] for i, tt in enumerate(tg)])
                n_eval += tg.size
            A1, A2 = A[0::2], A[1::2]
            X = 0.5 * hk * (A1 + A2) + (math.sqrt(3) / 12.0) * hk**2 * (A2 @ A1 - A1 @ A2)
            b = _probe_vector(h, seg.modes, force)
            beta = hk * b + (math.sqrt(3) / 12.0) * hk**2 * ((A2 - A1) @ b)  # (m, dim)
            E = expm_batch(X)
            node_phi = np.empty((m + 1, dim, dim))
            node_phi[0] = Phi
            for j in range(m):
                Phi = E[j] @ Phi
                node_phi[j + 1] = Phi
            pieces.append({"t": t, "hk": hk, "X": X, "E": E, "beta": beta, "before": pending, "phi": node_phi,
                           "after": []})
            pending = []
    finally:
        h.piece = saved
    for S in pending + jumps.get(len(rec["segments"]), []):
        Phi = S @ Phi
        pieces[-1]["after"].append(S)
    return pieces, Phi, n_eval


def _chunk(pieces, rec, Phi, probes, n, H, T):
    """``P_n`` (P, n_dof, 2H + 1) of a chunk of probes: ψ along the pieces, the Floquet–Bloch
    condition, the harmonics."""
    dim = Phi.shape[0]
    psi = np.zeros((dim, probes.size), dtype=complex)
    psis = []
    for pc in pieces:
        for S in pc["before"]:
            psi = S @ psi
        t, E = pc["t"], pc["E"]
        G = _increments(pc["X"], pc["beta"], probes, pc["hk"])
        node_psi = np.empty((t.size, dim, probes.size), dtype=complex)
        node_psi[0] = psi
        rot = np.exp(1j * np.outer(t[:-1], probes))  # e^{iΩ_p t_j}, (m, P)
        for j in range(t.size - 1):
            psi = E[j] @ psi + G[j] * rot[j]
            node_psi[j + 1] = psi
        psis.append(node_psi)
    for S in pieces[-1]["after"]:
        psi = S @ psi
    lhs = np.exp(1j * probes * T)[:, None, None] * np.eye(dim) - Phi[None]
    dy0 = np.linalg.solve(lhs, psi.T[:, :, None])[:, :, 0].T  # (dim, P)
    return _harmonics([pc["t"] for pc in pieces], [pc["hk"] for pc in pieces], [pc["phi"] for pc in pieces], psis,
                      dy0, probes, n, H, T)


def _probe_vector(h, modes, force):
    """``b_m = (0, P_m M⁻¹ g, 0)`` of mode ``modes``, shape (dim,)."""
    P = h.mode_data(modes)["P"]
    acc = h.Minv @ force
    b = np.zeros(h.dim)
    b[h.n:2 * h.n] = acc if P is None else P @ acc
    return b


def _increments(X, beta, probes, hk):
    """``G`` (m, dim, P): the forced increment of one step (Magnus exponent ``X``) per unit
    ``e^{iΩ_p t_j}`` at its start.

    ``G`` is the top-right block of ``exp([[X, β], [0, μ]])``, ``μ = iΩ_p h`` (the state augmented
    by the probe ``e^{iΩ_pτ}``; the forcing is constant in a mode, so the commutator adds
    ``√3h²/12 (A₂ − A₁) b`` to ``β`` alone): ``Σ_{a,b} X^a β μ^b / (a + b + 1)!``.  The series
    (``X^a β`` shared by every probe) is used while ``‖X‖₁`` and ``|μ|`` are below 1/2 (terms
    beyond order 16 under 1e-20); otherwise the exponential of the real augmented matrix (with
    ``(cos, sin)(Ω_pτ)``, ``e^{iΩ_pτ}`` being ``(1, −i)`` in those coordinates)."""
    m, dim = X.shape[0], X.shape[1]
    mu = 1j * hk * probes
    if float(np.max(np.abs(X).sum(axis=-2))) <= 0.5 and float(np.max(np.abs(mu))) <= 0.5:
        Q = 16
        powers = [beta]
        for _ in range(Q):
            powers.append(np.einsum("mij,mj->mi", X, powers[-1]))
        fact = [float(math.factorial(k)) for k in range(Q + 2)]
        G = np.zeros((m, dim, probes.size), dtype=complex)
        for a in range(Q + 1):
            c = sum(mu**b / fact[a + b + 1] for b in range(Q + 1 - a))  # (P,)
            G += powers[a][:, :, None] * c[None, None, :]
        return G
    P = probes.size
    G = np.empty((m, dim, P), dtype=complex)
    size = dim + 2
    chunk = max(1, _BATCH_FLOATS // max(1, m * size * size))
    for lo in range(0, P, chunk):
        w = probes[lo:lo + chunk]
        aug = np.zeros((m, w.size, size, size))
        aug[:, :, :dim, :dim] = X[:, None]
        aug[:, :, :dim, dim] = beta[:, None]
        aug[:, :, dim, dim + 1] = -hk * w
        aug[:, :, dim + 1, dim] = hk * w
        Ea = expm_batch(aug.reshape(-1, size, size)).reshape(m, w.size, size, size)
        G[:, :, lo:lo + w.size] = np.moveaxis(Ea[:, :, :dim, dim] - 1j * Ea[:, :, :dim, dim + 1], 1, 2)
    return G


def _harmonics(times, weights, Phis, psis, dy0, probes, n, H, T):
    """``P_n = (1/T)∫ e^{−i(Ω_p + nω)τ} δq(τ) dτ`` by the end-corrected trapezoidal rule per segment."""
    omega = 2.0 * math.pi / T
    orders = np.arange(-H, H + 1)
    out = np.zeros((probes.size, n, 2 * H + 1), dtype=complex)
    for t, hk, node_phi, node_psi in zip(times, weights, Phis, psis):
        dy = node_phi @ dy0 + node_psi  # (N, dim, P)
        q, v = dy[:, :n], dy[:, n:2 * n]
        w = np.full(t.size, hk)
        w[0] = w[-1] = 0.5 * hk
        demod = np.exp(-1j * np.outer(t, probes))  # (N, P)
        harm = np.exp(-1j * np.outer(t, orders * omega))  # (N, 2H+1)
        z = (w[:, None, None] * q) * demod[:, None, :]  # w_j e^{−iΩ_p t_j} δq(t_j): (N, n, P)
        out += np.tensordot(z, harm, axes=([0], [0])).transpose(1, 0, 2)
        # Euler–Maclaurin: − h²/12 (f'(b) − f'(a)), f' = e^{−iντ}(δq' − iν δq), ν = Ω_p + nω
        nu = probes[:, None] + orders[None] * omega  # (P, 2H+1)
        for j, sign in ((-1, -1.0), (0, 1.0)):
            e = demod[j][:, None, None] * harm[j][None, None, :]  # (P, 1, 2H+1)
            fp = e * (v[j].T[:, :, None] - 1j * nu[:, None, :] * q[j].T[:, :, None])
            out += sign * (hk**2 / 12.0) * fp
    return out / T
