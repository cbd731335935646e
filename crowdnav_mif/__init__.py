"""crowdnav-mif: robot crowd navigation in the Edinburgh Informatics Forum with MIF-WLSTM.

Importing the package registers the Gymnasium ids (Gymnasium 1.x loads no plugins by
itself); ``gym.make("crowdnav_mif:CrowdNavForum-v0")`` also works. Registration uses string
entry points, so this import does not load the environment code.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence
    from importlib.machinery import ModuleSpec
    from types import ModuleType

__version__ = "0.1.0"

#: Gymnasium id -> registration kwargs. ``crowd`` picks replayed real pedestrians or the
#: synthetic forum crowd (replay falls back to synthetic when no data directory is set).
ENV_IDS: dict[str, dict[str, str]] = {
    "CrowdNavForum-v0": {"crowd": "replay"},
    "CrowdNavForumSynthetic-v0": {"crowd": "synthetic"},
}
ENV_ENTRY_POINT = "crowdnav_mif.envs.crowdnav_env:CrowdNavForumEnv"


#: the subpackages whose folders sit beside crowdnav_mif/ in a source checkout
CHECKOUT_SUBPACKAGES = ("crowdnav_mif.envs", "crowdnav_mif.agents")


class _CheckoutFinder:
    """Finds ``crowdnav_mif.envs`` / ``.agents`` in the top-level folders of a source checkout.

    The wheel installs envs/ and agents/ inside crowdnav_mif (pyproject's ``package-dir``); in
    the checkout they sit beside it. This finder, first on ``sys.meta_path``, takes them from
    the checkout this package was imported from, whichever checkout an editable install (or
    none) points at, so code of two checkouts is never mixed.
    """

    def __init__(self, root: str) -> None:
        self.root = root

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        """The spec of ``fullname`` in the checkout; None for any other module."""
        if fullname not in CHECKOUT_SUBPACKAGES:
            return None
        from importlib.machinery import PathFinder

        return PathFinder.find_spec(fullname, [self.root])


def _find_checkout_subpackages() -> None:
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    if (here / "envs").is_dir() or not (here.parent / "pyproject.toml").is_file():
        return  # an installed wheel (or no checkout around this folder)
    root = str(here.parent)
    if not any(getattr(f, "root", None) == root and type(f).__name__ == "_CheckoutFinder"
               for f in sys.meta_path):
        sys.meta_path.insert(0, _CheckoutFinder(root))


def _register_envs() -> None:
    import gymnasium as gym

    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENV_ENTRY_POINT, kwargs=dict(kwargs))


_find_checkout_subpackages()
_register_envs()
