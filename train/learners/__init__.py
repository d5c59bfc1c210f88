"""The learners: ``sb3`` (Stable-Baselines3 PPO, ``coop-push train``) and ``rllib`` (RLlib PPO,
``coop-push rllib``), what both share (``process``: signals and threads) and ``frameworks``, the table
that trains and loads a run by its framework."""
