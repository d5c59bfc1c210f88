# BenchMARL's MLP (layers/mlp) with the coop-push recipe's hidden layers (experiment=coop_push
# selects it for the actor and the critic).
defaults:
  - layers/mlp@_here_
  - _self_

num_cells: [128, 128]
