"""Training settings, the method table, the seed ranges and the generated flags (no torch, SB3 or Ray):
``settings`` (:class:`~train.config.settings.PPOSettings`, ``TrainConfig``, ``RLlibConfig``, recipes),
``methods`` (every learned method's one name), ``seeds`` and ``flags``."""
