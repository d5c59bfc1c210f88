# BenchMARL task coop_push/random: reference task "random". Keys: the configuration keywords of
# coop_env.make_config (task and render_mode excepted); a key left out keeps its default
# (coop_env.config.DEFAULTS), e.g. task.max_cycles=200 or task.preset=paper on the command line.
defaults:
  - coop_push_random_config
  - _self_
