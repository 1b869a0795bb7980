"""The local Dask cluster of a sweep listens on the loopback interface only."""

from __future__ import annotations

import ipaddress

import psutil

from ibvs_sim.sweep.run import sweep_client


def _listening(pids: list[int]) -> list[tuple[int, str, int]]:
    out = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.append((pid, c.laddr.ip, c.laddr.port))
    return out


def test_local_cluster_binds_every_socket_to_loopback() -> None:
    me = psutil.Process()
    before = {(ip, port) for _, ip, port in _listening([me.pid])}
    with sweep_client(1) as client:
        workers = [p.pid for p in me.children(recursive=True)]
        found = [s for s in _listening([me.pid, *workers]) if (s[1], s[2]) not in before]
        sched_port = int(client.scheduler.address.rsplit(":", 1)[1])
    assert workers, "the cluster should run its worker in another process"
    ports = {port for _, _, port in found}
    assert sched_port in ports  # the scheduler itself was seen
    assert any(pid != me.pid for pid, _, _ in found)  # and a worker or nanny
    assert len(found) >= 3  # scheduler, its HTTP endpoints, the worker
    for pid, ip, port in found:
        assert ipaddress.ip_address(ip).is_loopback, (pid, ip, port)
