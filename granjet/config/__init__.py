"""The config stage: one validated settings tree, what it implies, and what a run costs.

- :mod:`.settings`: the frozen dataclass tree loaded from TOML (:class:`Config`), its
  validation and its description;
- :mod:`.contact`: the contact law, time step and units a config implies;
- :mod:`.derived`: the box, step counts, cadences, feed lines and margins it implies;
- :mod:`.shipped`: the templates and example configs granjet ships (``inputs/``);
- :mod:`.plan`: what a run will cost before it starts.

The names most callers need are re-exported here: ``granjet.config.load(...)``.
"""

from granjet.config.settings import (DEFAULT_CONFIG, ENGINES, Config, allowed, check,
                                     config_name, describe, from_dict, load, locate, setting)
from granjet.config.shipped import EXAMPLES, INPUTS, REPO

__all__ = ["Config", "DEFAULT_CONFIG", "ENGINES", "EXAMPLES", "INPUTS", "REPO", "allowed",
           "check", "config_name", "describe", "from_dict", "load", "locate", "setting"]
