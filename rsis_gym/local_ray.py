"""A local Ray that only this machine can reach: no dashboard, every server on the loopback address.

``ray.init()`` on Linux gives the node the machine's routable address and its servers (GCS,
raylet, workers) listen on all interfaces; passing ``_node_ip_address="127.0.0.1"`` does not
change that, since Ray replaces a loopback node address by the routable one. Ray's local-only
mode does: with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (the default on macOS and Windows) the node
address is the loopback one and every server binds to it. :func:`init_local_ray` starts Ray in
that mode, without the dashboard and without usage statistics (unless the environment already
says otherwise), and warns if Ray did not come up on a loopback address.
"""

from __future__ import annotations

import ipaddress
import os
import warnings
from typing import Any

from rsis_gym.optional import require

#: Ray's environment switch for clusters; "0" is its local-only mode (node address 127.0.0.1).
CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


class ExposedRayWarning(UserWarning):
    """The local Ray came up on a routable address: other machines may reach its servers."""


def init_local_ray(num_cpus: int | None = None, **options: Any) -> str:
    """``ray.init`` a local Ray reachable from this machine only; returns the node address.

    Args:
        num_cpus: CPUs of the local Ray (``None``: all).
        options: further ``ray.init`` keyword arguments (e.g. ``log_to_driver=False``).

    Raises:
        ImportError: Ray is not installed (``pip install 'rsis-gym[ray]'``).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    local_only = os.environ.setdefault(CLUSTER_ENV, "0") == "0"
    ray = require("ray", "a local Ray")
    ray_constants = require("ray._private.ray_constants", "a local Ray")
    if local_only and getattr(ray_constants, "ENABLE_RAY_CLUSTER", False):
        # Ray reads the switch once, when it is first imported; this process imported it earlier.
        setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)  # noqa: B010 - a module attribute mypy cannot see
    ray.init(num_cpus=num_cpus, include_dashboard=False, **options)
    address = ray.util.get_node_ip_address()
    if not ipaddress.ip_address(address).is_loopback:
        warnings.warn(f"the local Ray runs on {address}, not on a loopback address: its servers may be reachable "
                      f"from other machines ({CLUSTER_ENV}={os.environ.get(CLUSTER_ENV)!r})", ExposedRayWarning,
                      stacklevel=2)
    return address
