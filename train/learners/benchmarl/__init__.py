"""BenchMARL experiments (trained by BenchMARL's own command line or
``coop_env.benchmarl_task.make_experiment``), loaded back as policies: ``loading``."""
