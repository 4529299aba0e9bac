"""The NNGPC criterion and its gradient as one compiled (numba) function.

:meth:`plantlab.controllers.nngpc.GPCCriterion.reference_value_and_grad` evaluates the
criterion with preassembled matrices and BLAS (about two numpy calls per prediction step);
:func:`value_and_grad` runs the definition directly, in normalised units: for ``k = 1..N2``
the regressor of ``yhat(t+k)`` (measured outputs where they exist, predictions after;
past inputs, then ``U`` held after ``Nu - 1``), one hidden layer, and the forward
recursion of ``d yhat(t+k) / d U_l`` (the document's eqs. 16-22: through the predicted
outputs and the input slots that hold ``U_l``); then the tracking and input-increment terms.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def value_and_grad(u: np.ndarray, w1: np.ndarray, w2: np.ndarray, slots: np.ndarray,
                   sizes: np.ndarray, scalars: np.ndarray, y_past: np.ndarray,
                   u_past: np.ndarray, target: np.ndarray, grad: np.ndarray) -> float:
    """``J(U)``, with ``dJ/dU`` written to ``grad``.

    Parameters
    ----------
    u : ndarray, shape (Nu,)
        Future inputs (volts).
    w1, w2 : ndarray
        The NNARX weights: ``w1 (H, n + m + 1)`` (output lags, input lags, bias) and
        ``w2 (H + 1,)`` (bias last).
    slots : ndarray, shape (N2, H, Nu)
        ``d a_k / d U_l``: the input weights of step ``k``'s slots that hold ``U_l``, over
        ``u_std`` (``GPCCriterion``'s ``Wsum``).
    sizes : ndarray of int, ``[n, m, d, N1, N2, Nu]``
    scalars : ndarray, ``[u_mean, u_std, gain, rho, u_prev]``
        Input scaling, ``gain = y_std / s`` (the error's units), ``rho``, ``u(t-1)``.
    y_past, u_past : ndarray
        Normalised ``[y(t), .., y(t-n+1)]`` and ``[u(t-1), u(t-2), ..]``.
    target : ndarray, shape (N2,)
        Normalised references ``r(t+1) .. r(t+N2)``.
    grad : ndarray, shape (Nu,)
        Output.
    """
    n, m, d, n1, n2, nu = sizes[0], sizes[1], sizes[2], sizes[3], sizes[4], sizes[5]
    u_mean, u_std, gain, rho, u_prev = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    hidden = w1.shape[0]
    yhat = np.empty(n2 + 1)
    dy = np.zeros((n2 + 1, nu))
    act = np.empty(hidden)
    value = 0.0
    for l in range(nu):
        grad[l] = 0.0
    for k in range(1, n2 + 1):
        for h in range(hidden):
            act[h] = w1[h, n + m]
        for i in range(1, n + 1):
            y_reg = y_past[i - k] if k - i <= 0 else yhat[k - i]
            for h in range(hidden):
                act[h] += w1[h, i - 1] * y_reg
        for j in range(m):
            offset = k - d - j
            u_reg = (u_past[-offset - 1] if offset < 0
                     else (u[min(offset, nu - 1)] - u_mean) / u_std)
            for h in range(hidden):
                act[h] += w1[h, n + j] * u_reg
        out = w2[hidden]
        for h in range(hidden):
            act[h] = math.tanh(act[h])
            out += w2[h] * act[h]
        yhat[k] = out
        for l in range(nu):
            total = 0.0
            for h in range(hidden):
                inner = slots[k - 1, h, l]
                for i in range(1, min(n, k - 1) + 1):
                    inner += w1[h, i - 1] * dy[k - i, l]
                total += w2[h] * (1.0 - act[h] * act[h]) * inner
            dy[k, l] = total
        if k >= n1:
            err = target[k - 1] - yhat[k]
            value += gain * gain * err * err
            for l in range(nu):
                grad[l] -= 2.0 * gain * gain * err * dy[k, l]
    previous = u_prev
    for l in range(nu):
        du = u[l] - previous
        value += rho * du * du
        grad[l] += 2.0 * rho * du
        if l > 0:
            grad[l - 1] -= 2.0 * rho * du
        previous = u[l]
    return value
