"""Optional dependencies, checked in one place.

``require("pybullet")`` imports and returns the module, or raises
:class:`MissingDependencyError` naming the pip extra that provides it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from remobot_ros.errors import MissingDependencyError

#: import name -> (pip extra of remobot_ros, pip distribution name)
EXTRAS: dict[str, tuple[str, str]] = {
    "torch": ("encoders", "torch==2.13.0"),
    "transformers": ("encoders", "transformers"),
    "diffusers": ("diffusion", "diffusers"),
    "ot": ("core", "pot"),
    "pybullet": ("sim", "pybullet"),
    "cyclonedds": ("dds", "cyclonedds"),
    "rosbags": ("core", "rosbags"),
    "mcap": ("core", "mcap"),
    "matplotlib": ("plots", "matplotlib"),
    "imageio": ("plots", "imageio"),
    "PIL": ("plots", "pillow"),
    "bosdyn.client": ("spot", "bosdyn-client"),
    "bosdyn": ("spot", "bosdyn-client"),  # require() looks up the top-level package name
    "grpc": ("spot", "grpcio"),
    "cryptography": ("spot", "cryptography"),
    "ray": ("ray", "ray==2.58.0"),
}


def require(module: str, *, purpose: str = "") -> ModuleType:
    """Import ``module`` or raise an error that says how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra, dist = EXTRAS.get(module.split(".", maxsplit=1)[0], ("", module))
        hint = (
            f"pip install 'remobot_ros[{extra}]' (or: pip install {dist})"
            if extra and extra != "core"
            else f"pip install {dist}"
        )
        why = f" for {purpose}" if purpose else ""
        raise MissingDependencyError(
            f"the optional dependency {module!r} is needed{why} but is not installed: {hint}"
        ) from exc


def available(module: str) -> bool:
    """True when ``module`` can be imported (it is imported to find out)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True
