"""PPO with RLlib (Ray) on the PettingZoo env: ``algorithm`` (env, seeding, ``PPOConfig``),
``cluster`` (the Ray connection), ``training`` and ``loading``."""
