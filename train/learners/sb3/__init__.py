"""PPO with Stable-Baselines3 on one batched core, from the slot layout up: ``layout``, ``vec_env``,
``wrench``, ``venvs``, ``networks``, ``trained``, ``lean_ppo``, ``overlap``, ``checkpoint``,
``training`` and ``loading``."""
