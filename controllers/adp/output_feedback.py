"""H-infinity static output feedback (Gadewadikar, Lewis et al.; the seeds' "H-infinity OPFB
control theorem" and rotorcraft slide).

Plant ``x' = A x + B u + D d``, measured outputs ``y = C x``, control ``u = -K y``, cost
output ``|z|^2 = x'Qx + u'Ru``. A static gain ``K`` makes ``A - B K C`` stable with an L2 gain
from ``d`` to ``z`` below ``gamma`` if and only if ``(A, C)`` is detectable and there are
``L`` and ``P = P' > 0`` with

``K C = R^-1 (B'P + L)``  and
``P A + A'P + Q + gamma^-2 P D D'P - P B R^-1 B'P + L'R^-1 L = 0``.

:func:`hinf_static_output_feedback` is their iterative algorithm: from ``L_0 = 0``, solve
the Riccati equation for ``P_j`` (scipy's CARE with inputs ``[B D]``, weight
``diag(R, -gamma^2 I)`` and state weight ``Q + L_j'R^-1 L_j``), take the least-squares gain
``K_{j+1} = R^-1 (B'P_j + L_j) C' (C C')^-1`` and ``L_{j+1} = R K_{j+1} C - B'P_j``, until
``L`` stops changing; with ``C = I`` it is H-infinity state feedback (``L = 0``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.linalg

from plantlab.controllers.adp.basis import ADPError, IterateHistory, cost_weights


@dataclasses.dataclass
class OutputFeedbackResult:
    """Outcome of :func:`hinf_static_output_feedback`.

    Attributes
    ----------
    k : ndarray, shape (m, p)
        Output gain, ``u = -K y``.
    p : ndarray, shape (n, n)
        Riccati solution of the last iteration.
    l : ndarray, shape (m, n)
        The theorem's ``L``.
    history : IterateHistory
        ``K`` per iteration with ``||L_{j+1} - L_j||_F`` as residual (the design raises
        rather than return an unconverged gain).
    """

    k: np.ndarray
    p: np.ndarray
    l: np.ndarray
    history: IterateHistory


def hinf_static_output_feedback(a: Any, b: Any, c: Any, d: Any, q: Any, r: Any, gamma: float,
                                tol: float = 1e-10, max_iter: int = 1000
                                ) -> OutputFeedbackResult:
    """The iterative H-infinity static output-feedback design (module docstring).

    Parameters
    ----------
    a, b, c, d : array_like
        ``A`` (n x n), ``B`` (n x m), ``C`` (p x n, full row rank), ``D`` (n x q).
    q, r : array_like
        State and control weights of the cost output.
    gamma : float
        Prescribed L2 gain.
    tol : float
        Stop when ``||L_{j+1} - L_j||_F <= tol (1 + ||L_j||_F)``.
    max_iter : int

    Raises
    ------
    ADPError
        If ``C`` is not of full row rank, a Riccati equation has no stabilising solution
        (gamma too small for this output set), the iteration does not converge, or its
        gain does not stabilise ``A - B K C``.
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    b = np.asarray(b, dtype=float).reshape(n, -1)
    d = np.asarray(d, dtype=float).reshape(n, -1)
    c = np.atleast_2d(np.asarray(c, dtype=float))
    if c.shape[1] != n or np.linalg.matrix_rank(c) < c.shape[0]:
        raise ADPError(f"C must have {n} columns and full row rank, got shape {c.shape}")
    if not (np.isfinite(gamma) and gamma > 0):
        raise ADPError(f"gamma must be a positive number, got {gamma}")
    m = b.shape[1]
    q, r = cost_weights(q, r, n, m)
    r_inv = np.linalg.inv(r)
    g = np.hstack([b, d])
    weight = scipy.linalg.block_diag(r, -gamma**2 * np.eye(d.shape[1]))
    right_inverse = c.T @ np.linalg.inv(c @ c.T)
    l, history = np.zeros((m, n)), IterateHistory()
    for j in range(max_iter):
        try:
            p = scipy.linalg.solve_continuous_are(a, g, q + l.T @ r_inv @ l, weight)
        except (np.linalg.LinAlgError, ValueError) as err:
            raise ADPError(f"gamma = {gamma:.6g}: iteration {j}: the Riccati equation has no "
                           f"stabilising solution ({err}); gamma is too small for these "
                           "outputs") from err
        k = r_inv @ (b.T @ p + l) @ right_inverse
        l_new = r @ k @ c - b.T @ p
        change = float(np.linalg.norm(l_new - l))
        history.append(k, change, j + 1)
        done = change <= tol * (1.0 + np.linalg.norm(l))
        l = l_new
        if done:
            break
    else:
        raise ADPError(f"gamma = {gamma:.6g}: the output-feedback iteration did not converge "
                       f"in {max_iter} iterations")
    if np.linalg.eigvals(a - b @ k @ c).real.max() >= 0:
        raise ADPError(f"gamma = {gamma:.6g}: the output gain does not stabilise A - B K C")
    return OutputFeedbackResult(k, p, l, history)


def hinf_norm(a: Any, d: Any, c: Any, rtol: float = 1e-9) -> float:
    """``||C (sI - A)^-1 D||_inf`` of a stable ``A``, by bisection on the bounded real
    lemma: ``gamma`` exceeds the norm iff the Hamiltonian
    ``[[A, D D'/gamma^2], [-C'C, -A']]`` has no eigenvalue on the imaginary axis.

    Raises
    ------
    ADPError
        If ``A`` is not Hurwitz (the norm is infinite).
    """
    a, d, c = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (a, d, c))
    if np.linalg.eigvals(a).real.max() >= 0:
        raise ADPError("A is not Hurwitz: the H-infinity norm is infinite")

    def above(gamma: float) -> bool:
        ham = np.block([[a, d @ d.T / gamma**2], [-c.T @ c, -a.T]])
        return bool(np.abs(np.linalg.eigvals(ham).real).min() > 1e-9 * max(1.0, gamma))

    lo, hi = 0.0, 1.0
    while not above(hi):
        lo, hi = hi, 2.0 * hi
    while hi - lo > rtol * hi:
        lo, hi = (lo, 0.5 * (lo + hi)) if above(0.5 * (lo + hi)) else (0.5 * (lo + hi), hi)
    return hi
