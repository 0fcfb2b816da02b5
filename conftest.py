"""Collection: a module that needs an optional extra when imported is not collected (for its
doctests) without that extra; its tests skip and name the extra."""

import importlib.util

collect_ignore = []
if importlib.util.find_spec("stable_baselines3") is None:
    collect_ignore.append("baselines/sb3_vec.py")  # the train extra
