# The coop-push recipe on BenchMARL's MAPPO (coop_env/benchmarl_algorithms.py; docs/ecosystem.md,
# "A recipe that learns"). Use with experiment=coop_push.
defaults:
  - coop_mappo_config
  - _self_

share_param_critic: True
clip_epsilon: 0.2
entropy_coef: 0.0
critic_coef: 1.0
loss_critic_type: "l2"
# GAE lambda (BenchMARL's yaml: 0.9)
lmbda: 0.95
minibatch_advantage: False
# per-minibatch advantage standardisation in the clipped PPO loss (BenchMARL: off)
normalize_advantage: True
# Gaussian with a learned state-independent std exp(log_std), log_std starting at scale_init
# (BenchMARL: the network outputs the std, tanh-squashed Gaussian)
state_independent_scale: True
scale_mapping: "exp"
scale_init: -0.5
use_tanh_normal: False
