"""Connecting to Ray: a local instance with no set-up, or a cluster by its address.

``agents/tune.py`` and ``agents/rllib_train.py`` call :func:`init`. Without an
address (and without ``RAY_ADDRESS``) Ray starts a local instance; with one it
connects to that cluster after checking, within a few seconds, that something
listens there, so a wrong address fails at once with a message naming it
instead of after Ray's long retry loop.

The workers get the code they run through Ray's runtime environment: the
``agents`` package is shipped with ``py_modules``, and ``hydroarm`` comes from
the worker's own ``pip install "hydroarm[ray]"``. ``HYDROARM_RAY_PIP=1`` also
asks Ray to install the same hydroarm version on each worker (``pip`` in the
runtime environment), for clusters whose nodes do not have it yet.

Ray's usage statistics are off (``RAY_USAGE_STATS_ENABLED=0``) unless the
environment sets that variable itself.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

AGENTS_DIR = Path(__file__).resolve().parent


class AddressError(RuntimeError):
    """A Ray address that cannot be reached."""


def _host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` of an address (``ray://`` prefix allowed); ``None`` for ``auto``/``local``."""
    if address in ("auto", "local"):
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise AddressError(f"Ray address {address!r}: expected HOST:PORT, ray://HOST:PORT or auto")
    return host, int(port)


def check_address(address: str, timeout: float = 3.0) -> None:
    """Raises :class:`AddressError` naming ``address`` if nothing accepts a connection there."""
    hp = _host_port(address)
    if hp is None:
        return
    try:
        with socket.create_connection(hp, timeout=timeout):
            pass
    except OSError as exc:
        raise AddressError(
            f"cannot reach the Ray cluster at {address!r} ({exc}); start one with "
            "`ray start --head` or pass the address it printed"
        ) from exc


def runtime_env() -> dict[str, Any]:
    """The runtime environment of every job: the ``agents`` package, and
    hydroarm's thread settings. With ``HYDROARM_RAY_PIP=1`` also hydroarm itself."""
    env: dict[str, Any] = {
        "py_modules": [str(AGENTS_DIR)],
        # Registers the hydroarm ids in every worker, so that plain ids such as
        # "hydroarm/Tracking-v0" resolve in remote env runners.
        "worker_process_setup_hook": "hydroarm.envs.register_envs",
    }
    if os.environ.get("HYDROARM_RAY_PIP") == "1":
        import hydroarm

        env["pip"] = [f"hydroarm[ray]=={hydroarm.__version__}"]
    return env


def init(address: str | None = None, *, num_cpus: int | None = None) -> str:
    """Starts or joins Ray and returns the address it is connected to.

    ``address`` (or ``RAY_ADDRESS``): ``None`` starts a local instance (with
    ``num_cpus`` CPUs, default all); otherwise the cluster's ``HOST:PORT``,
    ``ray://HOST:PORT`` or ``auto``.
    """
    # No usage statistics leave the machine unless the user asks for them.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    if ray.is_initialized():
        return str(ray.get_runtime_context().gcs_address)
    if address is not None:
        check_address(address)
        ray.init(address=address, runtime_env=runtime_env(), log_to_driver=True)
    else:
        ray.init(num_cpus=num_cpus, runtime_env=runtime_env(), include_dashboard=False)
    return str(ray.get_runtime_context().gcs_address)
