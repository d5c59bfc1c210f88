"""SB3's PPO update (``PPO.train``) with its forward and backward passes written out.

:class:`MlpUpdate` runs one update of an SB3 ``ActorCriticPolicy`` made of MLPs (``Linear`` +
``Tanh``/``ReLU`` actor and critic, shared or CTDE features, :class:`SliceExtractor`) with a
diagonal Gaussian: the same loss (clipped surrogate, value loss, entropy bonus; Schulman et al.
2017, eq. 7 and 9), the same minibatches (one ``np.random.permutation`` per epoch from numpy's
global generator, as SB3's rollout buffer draws them), the same gradient clipping and the
policy's own optimizer. The numbers are SB3's up to float32 rounding
(``tests/test_fast_update.py``). What it does differently, each measured with
``python docs/update_cost.py``:

- the matrix products through numpy's BLAS (``np.matmul``; OpenBLAS in numpy's wheels, faster
  than torch's MKL on these shapes on an AMD EPYC), with torch's number of threads (threadpoolctl);
- tanh: a rational approximation (Eigen's ``ptanh_float``: at most 5 float32 ulp from the exact
  value, below the rounding of the 128-term sums it is applied to) in one numba pass with the
  bias, where torch's correctly rounded Sleef tanh cost about as much as a 1024x128x128 product;
- no autograd graph and no distribution objects: the backward pass is the matrix products of
  each layer (weight gradients written straight into the parameters' ``.grad``, all views of one
  flat buffer, so the gradient clipping is one compiled pass), the activation derivatives and
  bias gradients in one pass per layer;
- the loss, its gradient with respect to the action means, values and log standard deviations,
  and the logged statistics in one compiled pass per minibatch (no ``.item()`` per statistic);
- the minibatches gathered once per epoch (one ``index_select`` per array), the layers'
  outputs written into buffers kept from update to update.

The compiled passes are in :mod:`train.learners.sb3.update_kernels`.

Anything else (other extractors, distributions, recurrent policies, SDE) is not
:func:`supported` and runs SB3's own ``train``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from threadpoolctl import ThreadpoolController
from torch import nn
from torch.optim import optimizer as optim_module

from train.learners.sb3 import update_kernels as uk
from train.learners.sb3.networks import SliceExtractor, _CTDEMlp
from train.learners.sb3.update_kernels import STATS, tanh_

__all__ = ["STATS", "MlpUpdate", "supported", "tanh_"]

#: the kernels' code of each activation module (None: no hidden layer)
_ACT = {None: uk.IDENTITY, nn.Tanh: uk.TANH, nn.ReLU: uk.RELU}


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
    (the head is in :func:`~train.learners.sb3.update_kernels.heads_and_loss`), on float32 numpy
    views: the products through numpy's BLAS (``np.matmul``), the rest compiled."""

    def __init__(self, hidden: list[nn.Linear], head: nn.Linear, activation: type[nn.Module] | None):
        self.layers, self.head = hidden, head
        self.act = _ACT[activation if hidden else None]
        self._buf: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}

    def bind(self) -> None:
        """numpy views of the hidden layers' weights, biases and gradients (taken once per update:
        the optimizer and the passes change them in place)."""
        self.w = [lin.weight.detach().numpy() for lin in self.layers]
        self.b = [lin.bias.detach().numpy() for lin in self.layers]
        self.g_w = [lin.weight.grad.numpy() for lin in self.layers]
        self.g_b = [lin.bias.grad.numpy() for lin in self.layers]

    def buffers(self, m: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(output, gradient of the pre-activation) of each layer for minibatches of ``m`` samples."""
        if m not in self._buf:
            self._buf[m] = ([np.empty((m, lin.out_features), np.float32) for lin in self.layers],
                            [np.empty((m, lin.out_features), np.float32) for lin in self.layers])
        return self._buf[m]

    def forward(self, x: np.ndarray) -> list[np.ndarray]:
        """The input of every hidden layer, then the last one's output (the head's input)."""
        outs = self.buffers(x.shape[0])[0]
        h, ins = x, []
        for k in range(len(self.layers)):
            ins.append(h)
            h = np.matmul(h, self.w[k].T, out=outs[k])
            uk.bias_act(h, self.b[k], self.act)
        return [*ins, h]

    def head_args(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """This net's tuple of :func:`~train.learners.sb3.update_kernels.heads_and_loss` for the
        minibatch input ``x`` (the head's input: the last layer's output buffer, or ``x`` without
        hidden layers; weights, gradients)."""
        head, m = self.head, x.shape[0]
        if self.layers:
            outs, grads = self.buffers(m)
            h, dz = outs[-1], grads[-1]
        else:
            h, dz = x, np.empty((m, head.in_features), np.float32)
        return (h, head.weight.detach().numpy(), head.bias.detach().numpy(), dz,
                head.weight.grad.numpy(), head.bias.grad.numpy(), self.act)

    def backward(self, ins: list[np.ndarray]) -> None:
        """Writes each hidden layer's weight and bias gradient into ``.grad``, from the gradient of
        the last one's pre-activation that :func:`~train.learners.sb3.update_kernels.heads_and_loss`
        wrote."""
        if not self.layers:
            return
        outs, grads = self.buffers(ins[0].shape[0])
        top = len(self.layers) - 1
        uk.act_backward(grads[top], outs[top], uk.IDENTITY, self.g_b[top])  # its bias gradient
        for k in range(top, -1, -1):
            np.matmul(grads[k].T, ins[k], out=self.g_w[k])
            if k:  # the layer below: d loss / d its output, times its activation's derivative
                np.matmul(grads[k], self.w[k], out=grads[k - 1])
                uk.act_backward(grads[k - 1], outs[k - 1], self.act, self.g_b[k - 1])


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
        self._flat: th.Tensor | None = None
        #: numpy's BLAS (the products), run on torch's number of threads during an update
        self._blas = ThreadpoolController().select(user_api="blas")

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
        critic's input and the heads' kernel's arguments, built once per update."""
        n, out = epoch_data["observations"].shape[0], []
        for s in range(0, n, batch_size):
            mb = {k: v[s:s + batch_size] for k, v in epoch_data.items()}
            x = mb["observations"].numpy()
            x_pi = x if self.actor_cols is None else x[:, :self.actor_cols]
            batch = tuple(mb[k].numpy() for k in ("actions", "log_probs", "advantages", "returns", "values"))
            out.append((x_pi, x, self.actor.head_args(x_pi), self.critic.head_args(x), batch))
        return out

    def _flat_grads(self) -> np.ndarray:
        """Every parameter's ``.grad`` as a view of one flat buffer (made once; again after SB3's
        ``zero_grad`` set them to None), which the passes overwrite whole each minibatch."""
        flat = self._flat
        if flat is None or any(p.grad is None or p.grad.untyped_storage().data_ptr() != flat.data_ptr()
                               for p in self.params):
            flat = self._flat = th.zeros(sum(p.numel() for p in self.params))
            offset = 0
            for p in self.params:
                p.grad = flat[offset:offset + p.numel()].view_as(p)
                offset += p.numel()
        return flat.numpy()

    def _clip_grad_norm(self, max_norm: float) -> None:
        """``th.nn.utils.clip_grad_norm_(params, max_norm)`` in one compiled pass over the flat
        gradient (the same scaling; the norm summed in another order, in float64)."""
        uk.clip_by_norm(self._flat_np, max_norm)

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
        :func:`~train.learners.sb3.update_kernels.heads_and_loss` takes them. Returns the
        per-minibatch statistics (``approx_kl`` of the last epoch only, as SB3 logs it) and the
        number of epochs started."""
        with self._blas.limit(limits=th.get_num_threads()):
            return self._run(rb, n_epochs, batch_size, coefs, max_grad_norm, target_kl)

    def _run(self, rb, n_epochs: int, batch_size: int, coefs: np.ndarray, max_grad_norm: float,
             target_kl: float | None) -> tuple[dict[str, list[float]], int]:
        policy, optimizer = self.policy, self.policy.optimizer
        data = self._rollout(rb)
        n = data["observations"].shape[0]
        self._flat_np = self._flat_grads()  # gradients written in place (SB3's zero_grad would set None)
        self.actor.bind()
        self.critic.bind()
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
                    uk.heads_and_loss(actor_args, critic_args, batch, log_std, g_log_std, coefs, stats[done])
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
