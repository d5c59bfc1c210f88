"""Recurrent PPO (``recurrent``): sb3-contrib's ``RecurrentPPO`` with an LSTM policy on the run's VecEnv stack.

A memoryless policy sees only the current errors; an LSTM can carry what the history tells about
the unknown friction (as the planner's adaptation does, eq. 28). ``recurrent`` trains sb3-contrib's
``RecurrentPPO("MlpLstmPolicy", ...)`` (:class:`RecurrentLeanPPO`; the policy is
:class:`train.learners.sb3.networks.LstmPolicy`) in ``shared`` mode (one LSTM policy for every
finger, one LSTM state per finger), ``ctde`` mode (the same actor; the critic's LSTM also reads
the critic's part of the state, :class:`train.learners.sb3.networks.CTDELstmPolicy`: recurrent
MAPPO) or ``centralized`` mode (one LSTM state per environment), with finger actions.

The same as the MLP recipe: the training VecEnv stack
(:func:`train.learners.sb3.venvs.build_training_venv`, with ``VecNormalize``), the PPO settings
(``n_steps``, the minibatch size from ``n_minibatches``, ``n_epochs``, the learning rate, ``gamma``,
``gae_lambda``, the clip range, the loss coefficients, gradient clipping), Adam with ``eps=1e-5``,
the ``net_arch`` actor and critic MLPs with their ``activation`` and ``log_std_init``, the
evaluation, the checkpoints and resuming.

Not the same: the observation passes through an LSTM (``lstm_hidden_size`` units, one layer; the
actor and the critic each have their own) before those MLPs, whose first layer therefore reads the
LSTM's output, not the observation; the LSTM weights keep PyTorch's initialisation (SB3's
orthogonal initialisation covers the MLPs and the heads only). The update is sb3-contrib's
``RecurrentPPO.train``: a minibatch is a contiguous stretch of the rollout in environment order
(the rollout is rotated at a random index, not shuffled), cut into sequences at episode starts and
environment boundaries, zero-padded and masked, and each sequence starts from the LSTM state
stored when it was collected (and runs through the LSTM in one call, ``LstmPolicy``, not in
sb3-contrib's loop over its steps). ``fast_update`` (the written-out MLP update) and ``overlap``
(the rollout worker) do not apply and are refused, as are ``residual`` and the wrench action. The
rollout is sb3-contrib's ``collect_rollouts`` (a time-limit truncated slot is bootstrapped one
forward pass at a time, not in one batched call as :class:`train.learners.sb3.lean_ppo.LeanPPO`
does).

Execution: :class:`train.learners.sb3.trained.RecurrentTrainedPolicy` carries the actor's LSTM
state per slot and zeroes it at ``reset(env_ids)``, what ``RecurrentPPO.predict`` does with
``episode_start``.
"""

from __future__ import annotations

from sb3_contrib import RecurrentPPO

from train.learners.sb3.lean_ppo import PhaseClock

__all__ = ["RecurrentLeanPPO"]


class RecurrentLeanPPO(PhaseClock, RecurrentPPO):
    """sb3-contrib's ``RecurrentPPO`` with :class:`train.learners.sb3.lean_ppo.LeanPPO`'s phase clocks
    (``phase_s``) and the attributes the training reads (no rollout worker, no written-out update)."""

    #: never the written-out MLP update (``TrainConfig`` refuses ``fast_update`` with ``recurrent``)
    fast_update = False
    #: no overlap: rollouts are collected in this process
    rollout_worker = None

    def _setup_model(self) -> None:
        super()._setup_model()
        self._start_phase_clock()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_worker", "fast_update"]

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        with self._timed("rollout"):
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)

    def train(self) -> None:
        with self._timed("update"):
            if not getattr(self.policy, "smooth_coef", 0.0):
                super().train()
                return
            # smooth_coef: each minibatch's mask reaches the policy before its evaluate_actions
            policy, get = self.policy, self.rollout_buffer.get

            def masked(batch_size=None):
                for data in get(batch_size):
                    policy.minibatch_mask = data.mask > 1e-8
                    yield data

            self.rollout_buffer.get = masked
            try:
                super().train()
            finally:
                del self.rollout_buffer.get
                policy.minibatch_mask = None
            self.logger.record("train/smoothness", policy.last_smoothness)
