"""SB3's PPO update (``PPO.train``) with its forward and backward passes written out.

:class:`MlpUpdate` runs one update of an SB3 ``ActorCriticPolicy`` made of MLPs (``Linear`` +
``Tanh``/``ReLU`` actor and critic, shared or CTDE features, :class:`SliceExtractor`) with a
diagonal Gaussian: the same loss (clipped surrogate, value loss, entropy bonus; Schulman et al.
2017, eq. 7 and 9), the same minibatches (one ``np.random.permutation`` per epoch from numpy's
global generator, as SB3's rollout buffer draws them), the same gradient clipping and the
policy's own optimizer. The numbers are SB3's up to float32 rounding
(``tests/test_fast_update.py``). What it does differently, each measured with
``python docs/update_cost.py``:

- tanh: a rational approximation (Eigen's ``ptanh_float``: at most 5 float32 ulp from the exact
  value, below the rounding of the 128-term sums it is applied to) in one numba pass, where
  torch's correctly rounded Sleef tanh cost about as much as a 1024x128x128 matrix product;
- no autograd graph and no distribution objects: the backward pass is the matrix products of
  each layer (weight gradients written straight into the parameters' ``.grad``);
- the loss, its gradient with respect to the action means, values and log standard deviations,
  and the logged statistics in one compiled pass per minibatch (no ``.item()`` per statistic);
- the minibatches gathered once per epoch (one ``index_select`` per array), the layers'
  outputs written into buffers kept from update to update.

Anything else (other extractors, distributions, recurrent policies, SDE) is not
:func:`supported` and runs SB3's own ``train``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from numba import njit
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from torch import nn
from torch.optim import optimizer as optim_module

from train.learners.sb3.networks import SliceExtractor, _CTDEMlp

__all__ = ["MlpUpdate", "supported", "tanh_"]

_tanh_backward = th.ops.aten.tanh_backward.grad_input
_threshold_backward = th.ops.aten.threshold_backward.grad_input

#: LLVM may fuse multiply-adds; no other fast-math (NaN and infinity behave as in torch)
_FASTMATH = {"contract"}


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy")
def _tanh_kernel(x: np.ndarray) -> None:  # pragma: no cover - compiled
    """tanh in place on a contiguous float32 vector: Eigen's rational approximation
    (``generic_fast_tanh_float``) of the input clamped to +-7.9."""
    c = np.float32(7.90531110763549805)
    for i in range(x.size):
        x0 = x[i]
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
        x[i] = (np.float32(1.0) if x0 > 0 else np.float32(-1.0)) if a > np.float32(9.0) else t


def tanh_(x: th.Tensor) -> th.Tensor:
    """``x.tanh_()`` for a contiguous float32 CPU tensor, to within 5 float32 ulp (see the module
    docstring); returns ``x``."""
    if x.dtype != th.float32 or not x.is_contiguous() or x.device.type != "cpu":
        raise ValueError(f"x must be a contiguous float32 CPU tensor, got {x.dtype} on {x.device}, "
                         f"contiguous={x.is_contiguous()}")
    _tanh_kernel(x.detach().numpy().reshape(-1))
    return x


#: the statistics of one minibatch, in the order :func:`_heads_and_loss` writes them
STATS = ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction", "approx_kl", "loss")
#: ``act`` codes of :func:`_heads_and_loss`: the activation before the heads
_ACT = {None: 0, nn.Tanh: 1, nn.ReLU: 2}


@njit(cache=True, fastmath={"contract", "reassoc"}, error_model="numpy")
def _heads_and_loss(actor, critic, batch, log_std, g_log_std, coefs, stats):  # pragma: no cover - compiled
    """The two heads (action means, value), SB3's PPO loss, its gradient and its statistics, and
    the heads' backward pass, for one minibatch of M samples, one sample at a time.

    ``actor`` = (H (M, h): the actor's last hidden output, W (A, h), b (A,), then written: d loss /
    d (pre-activation of H) (M, h), W.grad, b.grad, then the activation that produced H:
    :data:`_ACT`); ``critic`` likewise with a (1, h) head;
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
    if act == 1:
        for k in range(h.size):
            dz[k] *= np.float32(1.0) - h[k] * h[k]
    elif act == 2:
        for k in range(h.size):
            if not h[k] > np.float32(0.0):
                dz[k] = 0.0


def _mlp_layers(seq: nn.Sequential) -> tuple[list[nn.Linear], set[type[nn.Module]]] | None:
    """The Linear layers of a ``Linear, activation, Linear, activation, ...`` Sequential and the
    activation types, or None for anything else."""
    mods = list(seq)
    if len(mods) % 2:
        return None
    lins, acts = mods[0::2], mods[1::2]
    if not all(type(m) is nn.Linear for m in lins) or not all(type(a) in (nn.Tanh, nn.ReLU) for a in acts):
        return None
    return lins, {type(a) for a in acts}


def supported(policy: nn.Module) -> bool:
    """Whether :class:`MlpUpdate` computes this policy's update: an SB3 ``ActorCriticPolicy``
    (or a subclass that changes only how it is built) with flat Box observations and actions,
    MLP actor and critic of one activation, a diagonal Gaussian without SDE, and flatten (or,
    for the actor, :class:`SliceExtractor`) features."""
    if not isinstance(policy, ActorCriticPolicy):
        return False
    cls = type(policy)
    if any(getattr(cls, m) is not getattr(ActorCriticPolicy, m)
           for m in ("evaluate_actions", "extract_features", "_get_action_dist_from_latent")):
        return False
    if (not isinstance(policy.action_space, spaces.Box) or not isinstance(policy.observation_space, spaces.Box)
            or len(policy.action_space.shape) != 1 or type(policy.action_dist) is not DiagGaussianDistribution
            or policy.use_sde or getattr(policy, "squash_output", False)):
        return False
    if type(policy.mlp_extractor) not in (MlpExtractor, _CTDEMlp):
        return False
    nets = [_mlp_layers(policy.mlp_extractor.policy_net), _mlp_layers(policy.mlp_extractor.value_net)]
    if None in nets or len(nets[0][1] | nets[1][1]) > 1:
        return False
    if policy.share_features_extractor:
        ok = type(policy.features_extractor) is FlattenExtractor
    else:
        ok = (type(policy.pi_features_extractor) in (FlattenExtractor, SliceExtractor)
              and type(policy.vf_features_extractor) is FlattenExtractor)
    if not ok or type(policy.action_net) is not nn.Linear or type(policy.value_net) is not nn.Linear:
        return False
    known = [policy.log_std, *policy.action_net.parameters(), *policy.value_net.parameters(),
             *policy.mlp_extractor.parameters()]
    return {id(p) for p in policy.parameters()} == {id(p) for p in known}


class _Net:
    """The hidden layers of one MLP of the policy, with their forward and backward passes
    (the head is in :func:`_heads_and_loss`)."""

    def __init__(self, hidden: list[nn.Linear], head: nn.Linear, activation: type[nn.Module] | None):
        self.layers, self.head = hidden, head
        self.act = _ACT[activation if hidden else None]
        self._buf: dict[int, tuple[list[th.Tensor], list[th.Tensor]]] = {}

    def buffers(self, m: int) -> tuple[list[th.Tensor], list[th.Tensor]]:
        """(output, gradient of the pre-activation) of each layer for minibatches of ``m`` samples."""
        if m not in self._buf:
            self._buf[m] = ([th.empty(m, lin.out_features) for lin in self.layers],
                            [th.empty(m, lin.out_features) for lin in self.layers])
        return self._buf[m]

    def forward(self, x: th.Tensor) -> list[th.Tensor]:
        """The input of every hidden layer, then the last one's output (the head's input)."""
        outs, _ = self.buffers(x.shape[0])
        h, ins = x, []
        for k, lin in enumerate(self.layers):
            ins.append(h)
            h = th.addmm(lin.bias, h, lin.weight.t(), out=outs[k])
            if self.act == _ACT[nn.Tanh]:
                tanh_(h)
            else:
                h.relu_()
        return [*ins, h]

    def head_args(self, x: th.Tensor) -> tuple[np.ndarray, ...]:
        """This net's tuple of :func:`_heads_and_loss` for the minibatch input ``x`` (the head's
        input: the last layer's output buffer, or ``x`` without hidden layers; weights, gradients)."""
        head, m = self.head, x.shape[0]
        if self.layers:
            outs, grads = self.buffers(m)
            h, dz = outs[-1].numpy(), grads[-1].numpy()
        else:
            h, dz = x.numpy(), np.empty((m, head.in_features), np.float32)
        return (h, head.weight.detach().numpy(), head.bias.detach().numpy(), dz,
                head.weight.grad.numpy(), head.bias.grad.numpy(), self.act)

    def backward(self, ins: list[th.Tensor]) -> None:
        """Writes each hidden layer's weight and bias gradient into ``.grad``, from the gradient of
        the last one's pre-activation that :func:`_heads_and_loss` wrote."""
        if not self.layers:
            return
        grads = self.buffers(ins[0].shape[0])[1]
        for k in range(len(self.layers) - 1, -1, -1):
            lin, dz = self.layers[k], grads[k]
            th.mm(dz.t(), ins[k], out=lin.weight.grad)
            th.sum(dz, 0, out=lin.bias.grad)
            if k:
                dh = grads[k - 1]
                th.mm(dz, lin.weight, out=dh)
                if self.act == _ACT[nn.Tanh]:  # d tanh = 1 - tanh^2, from the layer's output
                    _tanh_backward(dh, ins[k], grad_input=dh)
                else:
                    _threshold_backward(dh, ins[k], 0.0, grad_input=dh)


class MlpUpdate:
    """PPO updates of one :func:`supported` policy (see the module docstring)."""

    def __init__(self, policy: ActorCriticPolicy):
        if not supported(policy):
            raise ValueError(f"policy must be an MLP ActorCriticPolicy with a diagonal Gaussian "
                             f"(see supported()), got {type(policy).__name__}")
        self.policy = policy
        mlp = policy.mlp_extractor
        pi, acts = _mlp_layers(mlp.policy_net)
        vf, acts_vf = _mlp_layers(mlp.value_net)
        act = next(iter(acts | acts_vf), None)
        self.actor = _Net(pi, policy.action_net, act)
        self.critic = _Net(vf, policy.value_net, act)
        ext = policy.features_extractor if policy.share_features_extractor else policy.pi_features_extractor
        #: the actor's input: the first ``actor_cols`` observation entries (CTDE) or all (None)
        self.actor_cols = ext.stop if isinstance(ext, SliceExtractor) else None
        self.params = list(policy.parameters())

    def _rollout(self, rb) -> dict[str, th.Tensor]:
        """The rollout buffer's arrays as (N, ...) float32 tensors, in SB3's flattened order."""
        def flat(a: np.ndarray) -> th.Tensor:
            a = a if rb.generator_ready else rb.swap_and_flatten(a)
            return th.from_numpy(np.ascontiguousarray(a, dtype=np.float32))

        n = rb.buffer_size * rb.n_envs
        data = {k: flat(getattr(rb, k)) for k in ("observations", "actions", "values", "log_probs",
                                                  "advantages", "returns")}
        data["observations"] = data["observations"].reshape(n, -1)
        data["actions"] = data["actions"].reshape(n, -1)
        for k in ("values", "log_probs", "advantages", "returns"):
            data[k] = data[k].reshape(n)
        return data

    def _minibatches(self, epoch_data: dict[str, th.Tensor], batch_size: int) -> list[tuple]:
        """Per minibatch of the epoch buffers (the same slices every epoch): the actor's and the
        critic's input and :func:`_heads_and_loss`'s arguments, built once per update."""
        n, out = epoch_data["observations"].shape[0], []
        for s in range(0, n, batch_size):
            mb = {k: v[s:s + batch_size] for k, v in epoch_data.items()}
            x = mb["observations"]
            x_pi = x if self.actor_cols is None else x[:, :self.actor_cols]
            batch = tuple(mb[k].numpy() for k in ("actions", "log_probs", "advantages", "returns", "values"))
            out.append((x_pi, x, self.actor.head_args(x_pi), self.critic.head_args(x), batch))
        return out

    def _clip_grad_norm(self, max_norm: float) -> None:
        """``th.nn.utils.clip_grad_norm_(params, max_norm)``: the same operations as its foreach
        path on one device and dtype (so the same numbers), without its per-call grouping."""
        grads = self.grads
        total = th.linalg.vector_norm(th.stack(th._foreach_norm(grads, 2.0)), 2.0)
        th._foreach_mul_(grads, th.clamp(max_norm / (total + 1e-6), max=1.0))

    def _adam_step(self) -> Callable[[], None]:
        """The policy optimizer's ``step``, or, for a fused Adam whose state exists (after its
        first step), the two kernels that step runs (``torch.optim.adam._fused_adam``: the
        steps counted, then ``torch._fused_adam_``, on the same lists in the same order: the same
        numbers) without the per-call grouping, hooks and profiler records around them."""
        opt = self.policy.optimizer
        groups = opt.param_groups
        g = groups[0] if len(groups) == 1 else {}
        plain = (type(opt) is th.optim.Adam and g.get("fused") and not g.get("amsgrad") and not g.get("maximize")
                 and not g.get("decoupled_weight_decay") and not g.get("capturable")
                 and not g.get("differentiable") and not opt._optimizer_step_pre_hooks
                 and not opt._optimizer_step_post_hooks and not optim_module._global_optimizer_pre_hooks
                 and not optim_module._global_optimizer_post_hooks
                 and not any(isinstance(b, th.Tensor) for b in g["betas"])
                 and all(p in opt.state and p.grad is not None for p in g["params"]))
        if not plain:
            return opt.step
        params = list(g["params"])
        grads = [p.grad for p in params]
        state = [opt.state[p] for p in params]
        exp_avgs, exp_avg_sqs = [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state]
        steps = [s["step"] for s in state]

        def step() -> None:
            beta1, beta2 = g["betas"]
            th._foreach_add_(steps, 1)
            th._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, amsgrad=False, lr=g["lr"],
                            beta1=beta1, beta2=beta2, weight_decay=g["weight_decay"], eps=g["eps"],
                            maximize=False, grad_scale=None, found_inf=None)
        return step

    def run(self, rb, n_epochs: int, batch_size: int, coefs: np.ndarray, max_grad_norm: float,
            target_kl: float | None) -> tuple[dict[str, list[float]], int]:
        """All epochs of one update on the rollout buffer ``rb``. ``coefs`` as
        :func:`_heads_and_loss` takes them. Returns the per-minibatch statistics (``approx_kl`` of
        the last epoch only, as SB3 logs it) and the number of epochs started."""
        policy, optimizer = self.policy, self.policy.optimizer
        data = self._rollout(rb)
        n = data["observations"].shape[0]
        for p in self.params:  # gradients written in place (SB3's zero_grad would set None)
            if p.grad is None:
                p.grad = th.zeros_like(p)
        self.grads = [p.grad for p in self.params]
        epoch_data = {k: th.empty_like(v) for k, v in data.items()}
        minibatches = self._minibatches(epoch_data, batch_size)
        step = self._adam_step() if optimizer.state else None
        log_std, g_log_std = policy.log_std.detach().numpy(), policy.log_std.grad.numpy()
        stats = np.zeros((n_epochs * len(minibatches), len(STATS)))
        done = kl_from = 0
        epochs = 0
        with th.no_grad():
            for _ in range(n_epochs):
                epochs += 1
                idx = th.from_numpy(np.random.permutation(n))  # as RolloutBuffer.get draws it
                for k, v in data.items():
                    th.index_select(v, 0, idx, out=epoch_data[k])
                kl_from = done
                stop = False
                for x_pi, x, actor_args, critic_args, batch in minibatches:
                    pi_ins = self.actor.forward(x_pi)
                    vf_ins = self.critic.forward(x)
                    _heads_and_loss(actor_args, critic_args, batch, log_std, g_log_std, coefs, stats[done])
                    done += 1
                    if target_kl is not None and stats[done - 1, 4] > 1.5 * target_kl:
                        stop = True
                        break
                    self.actor.backward(pi_ins[:-1])
                    self.critic.backward(vf_ins[:-1])
                    self._clip_grad_norm(max_grad_norm)
                    if step is None:
                        optimizer.step()  # its first: creates the state
                        step = self._adam_step()
                    else:
                        step()
                if stop:
                    break
        hist = {k: stats[:done, j].tolist() for j, k in enumerate(STATS)}
        hist["approx_kl"] = stats[kl_from:done, 4].tolist()
        return hist, epochs
