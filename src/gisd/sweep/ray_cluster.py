"""A sweep on a Ray cluster: every item a Ray task in a fresh worker process, at most `workers` in flight.

Ray is an optional extra (`pip install 'gisd[ray]'`); gisd must be installed on every node and the sweep's
folder lie on a filesystem they share.
"""

from __future__ import annotations

import socket

from gisd.errors import UserError
from gisd.sweep.plan import names
from gisd.sweep.results import Report, RunResult, one_line, result_line
from gisd.sweep.worker import run_item

INSTALL_RAY = "pip install 'gisd[ray]'"
RAY_PROBE_TIMEOUT_S = 5.0
"""How long to wait for a Ray address to accept a connection and answer as a gRPC server."""
HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""A client's HTTP/2 connection preface: the magic string, then an empty SETTINGS frame."""
SETTINGS_FRAME = 0x04
"""The type of the frame a gRPC server sends first (byte 3 of its 9-byte frame header)."""


def require_ray():
    """The `ray` module; UserError, saying how to install it, where it is not installed."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray needs Ray, an optional extra: {INSTALL_RAY}") from None
    return ray


def connect_ray(address: str, timeout: float = RAY_PROBE_TIMEOUT_S):
    """`ray` connected to the cluster at `address` (host:port of its GCS, ray://host:port, or auto).

    The address is probed first (`probe_ray`), because `ray.init` retries an address where no Ray listens
    for minutes.
    :raises UserError: Ray is not installed, the address does not answer as a Ray cluster within
        `timeout` seconds, or the cluster refuses this client (its authentication token).
    """
    ray = require_ray()
    probe_ray(address, timeout)
    import logging

    try:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
    except Exception as exc:
        raise UserError(f"cannot connect to the Ray cluster at {address}: {one_line(exc)}") from None
    return ray


def probe_ray(address: str, timeout: float = RAY_PROBE_TIMEOUT_S) -> None:
    """UserError, within about `timeout` seconds, unless `address` answers as a gRPC server, as a Ray GCS and a
    Ray Client server do: connect, send the HTTP/2 preface, and read the SETTINGS frame a gRPC server answers with.

    Ray itself offers no bounded check: `ray.init` takes no timeout, and on an address where nothing listens
    it retries its GCS connection 20 times, about 40 s each (Ray 2.61), before it gives up. A TCP connection
    alone would pass any server on that port, so the probe reads the first frame of the answer too.
    """
    if address == "auto":  # ray.init finds the cluster started on this machine
        return
    client = address.startswith("ray://")
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep:
        host, port = hostport, "10001" if client else "6379"
    try:
        port_number = int(port)
    except ValueError:
        raise UserError(f"--ray: expected HOST:PORT, ray://HOST:PORT or auto, got {address!r}") from None
    try:
        with socket.create_connection((host.strip("[]"), port_number), timeout=timeout) as s:
            s.sendall(HTTP2_PREFACE)
            head = s.recv(9)
    except TimeoutError:
        raise UserError(f"cannot reach the Ray cluster at {address}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise UserError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc}") from None
    if len(head) < 4 or head[3] != SETTINGS_FRAME:
        expected = (
            "its Ray Client server (ray://HOST:10001)"
            if client
            else "the GCS port of its head (6379 unless `ray start --port` said otherwise)"
        )
        raise UserError(f"{address} answers, but not as a Ray cluster; give {expected}")


def run_ray(items: list, workers: int | None, address: str, report: Report) -> list[RunResult]:
    """Train the items (`RunSpec`s and `SeedGroup`s) as Ray tasks, `workers` in flight (None: all); a Ctrl-C
    cancels the tasks, each run keeping its last checkpoint."""
    ray = connect_ray(address)
    results = []
    try:
        # a fresh worker process per run (max_calls=1), as locally; a crashed one is reported, not retried:
        # running the sweep again resumes it from its checkpoint
        task = ray.remote(max_calls=1, max_retries=0)(run_item)
        report(
            f"  {ray.cluster_resources().get('CPU', 0):g} CPUs in the cluster, {max(s.threads for s in items)} per run"
        )
        pending, running = list(items), {}
        try:
            while pending or running:
                while pending and (workers is None or len(running) < workers):
                    item = pending.pop(0)
                    running[task.options(name=item.name, num_cpus=item.threads).remote(item)] = item
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    item = running.pop(ref)
                    try:
                        got = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        got = [RunResult(name, "failed", error=one_line(exc)) for name in names(item)]
                    for result in got:
                        report(result_line(result))
                    results.extend(got)
        except KeyboardInterrupt:
            report("interrupted: cancelling the Ray tasks (each run keeps its last checkpoint)")
            for ref, item in running.items():
                ray.cancel(ref)
                results += [RunResult(name, "stopped", error="cancelled") for name in names(item)]
            results += [RunResult(name, "stopped", error="not started") for item in pending for name in names(item)]
    finally:
        ray.shutdown()
    return results
