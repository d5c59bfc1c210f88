"""The compiled passes of the written-out PPO update (:mod:`train.learners.sb3.fast_update`).

Elementwise and per-sample work on float32 numpy views of the update's buffers: the hidden
layers' bias and activation (tanh as Eigen's rational approximation, within 5 float32 ulp), the
two heads with SB3's PPO loss and its gradient (Schulman et al. 2017, eq. 7 and 9), the
activation derivatives with the bias gradients, and the gradient clipping.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from numba import njit

__all__ = ["IDENTITY", "RELU", "STATS", "TANH", "act_backward", "bias_act", "clip_by_norm", "heads_and_loss",
           "tanh_", "tanh_kernel"]

#: activation codes of the kernels (the activation before a layer's output)
IDENTITY, TANH, RELU = 0, 1, 2

#: LLVM may fuse multiply-adds; no other fast-math (NaN and infinity behave as in torch)
_FASTMATH = {"contract"}


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", inline="always")
def _tanh32(x0):  # pragma: no cover - compiled
    """tanh of one float32: Eigen's rational approximation (``generic_fast_tanh_float``) of the
    input clamped to +-7.9."""
    c = np.float32(7.90531110763549805)
    v = c if x0 > c else x0  # NaN stays NaN
    v = -c if v < -c else v
    v2 = v * v
    p = v2 * np.float32(-2.76076847742355e-16) + np.float32(2.00018790482477e-13)
    p = v2 * p + np.float32(-8.60467152213735e-11)
    p = v2 * p + np.float32(5.12229709037114e-08)
    p = v2 * p + np.float32(1.48572235717979e-05)
    p = v2 * p + np.float32(6.37261928875436e-04)
    p = v2 * p + np.float32(4.89352455891786e-03)
    q = v2 * np.float32(1.19825839466702e-06) + np.float32(1.18534705686654e-04)
    q = v2 * q + np.float32(2.26843463243900e-03)
    q = v2 * q + np.float32(4.89352518554385e-03)
    t = v * p / q
    a = abs(x0)
    t = x0 if a < np.float32(0.0004) else t  # tanh(x) rounds to x there, and to +-1 above 9
    return (np.float32(1.0) if x0 > 0 else np.float32(-1.0)) if a > np.float32(9.0) else t


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def tanh_kernel(x: np.ndarray) -> None:  # pragma: no cover - compiled
    """tanh in place on a contiguous float32 vector (:func:`_tanh32`)."""
    for i in range(x.size):
        x[i] = _tanh32(x[i])


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def bias_act(x, b, act):  # pragma: no cover - compiled
    """A hidden layer's output in place from its product ``x`` (M, n): act(x + b), ``act`` one of
    the codes above (tanh: :func:`_tanh32`; relu as torch's: NaN stays NaN)."""
    for i in range(x.shape[0]):
        for k in range(x.shape[1]):
            v = x[i, k] + b[k]
            if act == TANH:
                v = _tanh32(v)
            elif act == RELU:
                v = np.float32(0.0) if v < np.float32(0.0) else v
            x[i, k] = v


def tanh_(x: th.Tensor) -> th.Tensor:
    """``x.tanh_()`` for a contiguous float32 CPU tensor, to within 5 float32 ulp (see the module
    docstring); returns ``x``."""
    if x.dtype != th.float32 or not x.is_contiguous() or x.device.type != "cpu":
        raise ValueError(f"x must be a contiguous float32 CPU tensor, got {x.dtype} on {x.device}, "
                         f"contiguous={x.is_contiguous()}")
    tanh_kernel(x.detach().numpy().reshape(-1))
    return x


#: the statistics of one minibatch, in the order :func:`heads_and_loss` writes them
STATS = ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction", "approx_kl", "loss")


@njit(cache=True, fastmath={"contract", "reassoc"}, error_model="numpy")
def heads_and_loss(actor, critic, batch, log_std, g_log_std, coefs, stats):  # pragma: no cover - compiled
    """The two heads (action means, value), SB3's PPO loss, its gradient and its statistics, and
    the heads' backward pass, for one minibatch of M samples, one sample at a time.

    ``actor`` = (H (M, h): the actor's last hidden output, W (A, h), b (A,), then written: d loss /
    d (pre-activation of H) (M, h), W.grad, b.grad, then the activation that produced H:
    one of the codes above); ``critic`` likewise with a (1, h) head;
    ``batch`` = (actions (M, A), old log-probabilities, advantages, returns, old values);
    ``coefs`` = (clip range, value clip range or NaN, ent_coef, vf_coef, normalize advantages
    0/1). Writes d loss / d log_std and
    :data:`STATS`. Elementwise as torch computes it (``torch.distributions.Normal``, eq. 7 and 9
    of Schulman et al. 2017), in float32; the losses summed in float64.
    """
    hp, wa, ba, dzp, g_wa, g_ba, act_p = actor
    hv, wv, bv, dzv, g_wv, g_bv, act_v = critic
    actions, old_log_prob, advantages, returns, old_values = batch
    M, A = actions.shape
    f32 = np.float32
    clip, clip_vf, ent_coef, vf_coef = f32(coefs[0]), coefs[1], coefs[2], coefs[3]
    adv_mean, adv_scale = 0.0, 1.0
    if coefs[4] > 0 and M > 1:  # (adv - mean) / (std + 1e-8), std with Bessel's correction
        s = 0.0
        for i in range(M):
            s += advantages[i]
        adv_mean = s / M
        s = 0.0
        for i in range(M):
            s += (advantages[i] - adv_mean) ** 2
        adv_scale = math.sqrt(s / (M - 1)) + 1e-8
    scale = np.exp(log_std)  # Normal(mean, exp(log_std)): var = scale^2, log(scale)
    var2 = f32(2.0) * scale * scale
    log_scale = np.log(scale)
    log_sqrt_2pi = f32(math.log(math.sqrt(2.0 * math.pi)))
    lo, hi = f32(1.0) - clip, f32(1.0) + clip
    g_wa[:] = 0.0
    g_ba[:] = 0.0
    g_wv[:] = 0.0
    g_bv[:] = 0.0
    dls = np.zeros(A)
    mean = np.empty(A, np.float32)
    d_mean = np.empty(A, np.float32)
    d_v = np.empty(1, np.float32)
    pg = vl = clipped = kl = 0.0
    for i in range(M):
        h = hp[i]
        for j in range(A):
            acc = f32(0.0)
            for k in range(h.size):
                acc += h[k] * wa[j, k]
            mean[j] = acc + ba[j]
        lp = f32(0.0)
        for j in range(A):
            d = actions[i, j] - mean[j]
            lp += -(d * d) / var2[j] - log_scale[j] - log_sqrt_2pi
        log_ratio = lp - old_log_prob[i]
        ratio = np.exp(log_ratio)
        adv = f32((advantages[i] - adv_mean) / adv_scale)
        l1 = adv * ratio
        l2 = adv * min(max(ratio, lo), hi)
        pg += min(l1, l2)
        clipped += abs(ratio - f32(1.0)) > clip
        kl += (ratio - 1.0) - log_ratio
        # torch.minimum's gradient: to the smaller input, half to each on a tie; the clamp's
        # gradient flows inside [lo, hi]
        w1 = f32(1.0) if l1 < l2 else (f32(0.5) if l1 == l2 else f32(0.0))
        w2 = (f32(1.0) - w1) if lo <= ratio <= hi else f32(0.0)
        g = -(adv * ratio) * (w1 + w2) / f32(M)  # d loss / d log_prob
        for j in range(A):
            d = actions[i, j] - mean[j]
            d_mean[j] = g * f32(2.0) * d / var2[j]
            dls[j] += g * (f32(2.0) * d * d / var2[j] - f32(1.0))
            g_ba[j] += d_mean[j]
        _head_backward(h, wa, d_mean, g_wa, dzp[i], act_p)
        # value head and loss: mse(returns, values), values optionally clipped around the old ones
        h = hv[i]
        acc = f32(0.0)
        for k in range(h.size):
            acc += h[k] * wv[0, k]
        v = acc + bv[0]
        dv = f32(1.0)
        if not np.isnan(clip_vf):  # old_values + clamp(values - old_values, -clip_vf, clip_vf)
            c = f32(clip_vf)
            diff = v - old_values[i]
            if diff > c or diff < -c:
                dv = f32(0.0)
            v = old_values[i] + min(max(diff, -c), c)
        err = v - returns[i]
        vl += err * err
        d_v[0] = f32(vf_coef) * f32(2.0) * err * dv / f32(M)
        g_bv[0] += d_v[0]
        _head_backward(h, wv, d_v, g_wv, dzv[i], act_v)
    entropy = 0.0  # the same for every sample: sum_j 0.5 + log(sqrt(2 pi)) + log(scale_j)
    for j in range(A):
        entropy += 0.5 + log_sqrt_2pi + log_scale[j]
        g_log_std[j] = dls[j] - ent_coef
    stats[0], stats[1], stats[2] = -pg / M, vl / M, -entropy
    stats[3], stats[4] = clipped / M, kl / M
    stats[5] = stats[0] + ent_coef * stats[2] + vf_coef * stats[1]


@njit(cache=True, fastmath={"contract", "reassoc"}, error_model="numpy")
def _head_backward(h, w, d_out, g_w, dz, act):  # pragma: no cover - compiled
    """One sample through a head backwards: W.grad += d_out h^T, dz = (W^T d_out) * act'(h)."""
    for k in range(h.size):
        dz[k] = 0.0
    for j in range(d_out.size):
        d = d_out[j]
        for k in range(h.size):
            g_w[j, k] += d * h[k]
            dz[k] += d * w[j, k]
    if act == TANH:
        for k in range(h.size):
            dz[k] *= np.float32(1.0) - h[k] * h[k]
    elif act == RELU:
        for k in range(h.size):
            if not h[k] > np.float32(0.0):
                dz[k] = 0.0


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def act_backward(dh, h, act, g_b):  # pragma: no cover - compiled
    """d loss / d pre-activation in place, ``dh *= act'(h)`` (tanh' = 1 - h^2, relu' = [h > 0],
    ``act`` as one of the codes above), and its column sums (the layer's bias gradient, summed in float64)
    into ``g_b``, in one pass over the (M, n) minibatch."""
    acc = np.zeros(dh.shape[1])
    for i in range(dh.shape[0]):
        for k in range(dh.shape[1]):
            d = dh[i, k]
            if act == TANH:
                d *= np.float32(1.0) - h[i, k] * h[i, k]
            elif act == RELU:
                d = d if h[i, k] > np.float32(0.0) else np.float32(0.0)
            dh[i, k] = d
            acc[k] += d
    for k in range(g_b.size):
        g_b[k] = acc[k]


@njit(cache=True, fastmath={"contract", "reassoc"}, error_model="numpy")
def clip_by_norm(g, max_norm):  # pragma: no cover - compiled
    """``clip_grad_norm_`` on the flat gradient ``g``: scale it by min(1, max_norm / (|g| + 1e-6))
    (the norm summed in float64)."""
    s = 0.0
    for i in range(g.size):
        s += np.float64(g[i]) * g[i]
    coef = np.float32(max_norm / (np.float32(math.sqrt(s)) + np.float32(1e-6)))
    if coef < np.float32(1.0):
        for i in range(g.size):
            g[i] *= coef
