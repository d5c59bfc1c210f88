"""Hydra search-path plugin: makes the coop-push tasks visible to BenchMARL's command line,
``python -m benchmarl.run algorithm=mappo task=coop_push/circle`` (see ``coop_env.benchmarl_task``).

Hydra imports every module under the ``hydra_plugins`` namespace when it looks for plugins. This one
does nothing unless the running Hydra app is BenchMARL's (``benchmarl`` imported): then it registers
the tasks (BenchMARL's registries, and their configs in Hydra's ``ConfigStore``) and appends
``coop_env/benchmarl_conf`` (the shipped recipes) to the config search path.
"""

from __future__ import annotations

import sys

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class CoopPushBenchMARLSearchPath(SearchPathPlugin):
    """Registers the coop-push tasks and appends ``coop_env/benchmarl_conf`` for BenchMARL's apps."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if "benchmarl" not in sys.modules:
            return
        from coop_env import benchmarl_task

        benchmarl_task.register()
        search_path.append(provider="coop-push", path=f"file://{benchmarl_task.CONF_DIR}")
