"""The Ray connection of ``coop-push rllib`` and ``coop-push sweep``: an embedded local Ray by
default (bound to 127.0.0.1, no dashboard, no usage reports), or an existing cluster with
``--address``; a wrong or unreachable address fails within seconds."""

from __future__ import annotations

import os
import socket
import time
from typing import Any

__all__ = ["CONNECT_TIMEOUT_S", "check_address", "connect", "shutdown"]

#: seconds a connection to --address may take before it is refused
CONNECT_TIMEOUT_S = 5.0


def check_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """``ValueError`` naming ``address`` unless a TCP connection to it opens within ``timeout``
    seconds (``ray.init`` itself retries for a long time on a wrong address)."""
    a = address.removeprefix("ray://")
    host, sep, port = a.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--address must be HOST:PORT (or ray://HOST:PORT, or auto), got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise ValueError(f"--address {address}: no Ray cluster reachable there within {timeout:g} s "
                         f"({e.strerror or e})") from None
    if os.environ.get("RAY_USE_TLS", "0") not in ("0", ""):
        return
    import grpc  # ray: optional (.[ray]); its GCS (and the Ray client server) speak gRPC

    channel = grpc.insecure_channel(f"{host}:{port}")
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    except grpc.FutureTimeoutError:
        raise ValueError(f"--address {address}: something listens there but it is not a Ray "
                         f"cluster (no gRPC answer within {timeout:g} s)") from None
    finally:
        channel.close()


def _is_loopback(address: str) -> bool:
    host = address.removeprefix("ray://").rpartition(":")[0]
    return host in ("127.0.0.1", "localhost", "::1", "[::1]")


def connect(address: str | None = None, num_cpus: int | None = None, quiet: bool = True) -> None:
    """Start an embedded local Ray (``address`` None; bound to 127.0.0.1, no dashboard) or join
    the cluster at ``address`` (``HOST:PORT``, ``ray://HOST:PORT`` or ``auto``). A wrong or
    unreachable address fails within seconds with ``ValueError`` naming it."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports leave the machine
    if address is None or _is_loopback(address):
        # Ray rewrites loopback addresses to the host's outward IP (services.
        # resolve_ip_for_localhost) unless its cluster mode is off: keep 127.0.0.1 so that the
        # embedded Ray binds to it, and a cluster bound to 127.0.0.1 is reachable
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    if address is not None and address != "auto":
        check_address(address)
        # bounded connection attempts: Ray's defaults retry for minutes on a wrong address
        os.environ.setdefault("RAY_gcs_rpc_server_connect_timeout_s", str(int(CONNECT_TIMEOUT_S)))
        os.environ.setdefault("RAY_py_gcs_connect_timeout_s", str(int(CONNECT_TIMEOUT_S)))
        os.environ.setdefault("RAY_gcs_server_port_wait_time_s", "2")
    import ray  # ray: optional (.[ray])
    from ray._private import ray_constants

    if ray.is_initialized():
        return
    if address is None or _is_loopback(address):
        ray_constants.ENABLE_RAY_CLUSTER = False  # (see above) if ray was imported before
    kw: dict[str, Any] = dict(log_to_driver=not quiet, configure_logging=True,
                              logging_level="ERROR")
    if address is None:
        # "local": a new Ray of our own, never a cluster that happens to run on this machine
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False,
                 _node_ip_address="127.0.0.1", **kw)
        return
    t0 = time.time()
    try:
        ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as e:
        raise ValueError(f"--address {address}: could not join a Ray cluster there within "
                         f"{time.time() - t0:.0f} s ({str(e).splitlines()[0] if str(e) else e!r})") from None


def shutdown() -> None:
    """Stop the Ray this process started or joined (nothing if Ray is not installed or not running)."""
    try:
        import ray  # ray: optional (.[ray])
    except ImportError:
        return
    if ray.is_initialized():
        ray.shutdown()
