# The coop-push recipe's batch layout, optimiser and networks (docs/ecosystem.md, "A recipe that
# learns"), with algorithm=coop_mappo or algorithm=coop_ippo and the networks
# model=layers/coop_push_mlp model@critic_model=layers/coop_push_mlp (BenchMARL's primary config
# lists the model after the experiment, so an experiment config cannot choose it).
defaults:
  - base_experiment
  - _self_

# 128 environments x 32 steps per batch, 5 epochs of 4 minibatches
on_policy_collected_frames_per_batch: 4096
on_policy_n_envs_per_worker: 128
on_policy_n_minibatch_iters: 5
on_policy_minibatch_size: 1024
lr: 0.001
adam_eps: 0.00001
# gradient norm clipped to 0.5
clip_grad_norm: True
clip_grad_val: 0.5
# the budget: 120 batches
max_n_frames: 491520
# every 12 batches, 16 deterministic episodes (eval/info/<metric>) and a checkpoint
evaluation_interval: 49152
checkpoint_interval: 49152
evaluation_episodes: 16
loggers: [csv]
render: False
checkpoint_at_end: True

