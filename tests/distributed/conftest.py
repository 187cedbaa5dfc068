"""tests/distributed/ runs in .venv-ray (``bash scripts/test_ray.sh``), where Ray is installed.

The main venv has no Ray (ray[rllib] pins an older gymnasium, DESIGN §8), so a plain
``pytest`` there leaves this folder out -- unless ``SWARMTOPO_REQUIRE_RAY=1`` (set by
scripts/test_ray.sh), where a missing Ray is an error, not a silent pass.
"""

from __future__ import annotations

import importlib.util
import os

if importlib.util.find_spec("ray") is None:
    if os.environ.get("SWARMTOPO_REQUIRE_RAY") == "1":
        raise RuntimeError(
            "tests/distributed needs Ray, which this Python cannot import: run them with "
            "'bash scripts/test_ray.sh' (it uses .venv-ray, made by scripts/setup_ray.sh)"
        )
    collect_ignore_glob = ["test_*.py"]
