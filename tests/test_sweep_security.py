"""Who may use a sweep's Dask cluster (armsync.sweep.dask_pool): our LocalCluster answers
only the holders of its per-sweep certificate, over TLS, on 127.0.0.1; a plain
``--scheduler`` address is logged as open to anyone, and a TLS one needs the client's
certificate in the Dask configuration.

One LocalCluster of one worker serves the whole file (a module fixture)."""

import asyncio
import ssl
import urllib.error
import urllib.request

import dask
import psutil
import pytest
from distributed import Client, Security
from distributed.comm import connect, parse_address

import dask_tasks
from armsync.errors import ArmsyncError
from armsync.sweep.dask_pool import ChunkRunner, plain_scheduler_warning

# Seconds an outsider's attempt may take: a refused TLS handshake ends in milliseconds, and
# a comm that hangs is as useless to an outsider as a refused one.
REFUSAL_WAIT_S = 5.0
LOOPBACK = "127.0.0.1"


@pytest.fixture(scope="module")
def sweep_cluster():
    """An open ChunkRunner of one worker, and the lines it logged; made under a Dask
    configuration that opts in to the scheduler's API routes (retire workers, ...), as a
    user's may."""
    lines = []
    routes = dask.config.get("distributed.scheduler.http.routes")
    with dask.config.set({"distributed.scheduler.http.routes":
                          [*routes, "distributed.http.scheduler.api"]}):
        with ChunkRunner(workers=1, log=lines.append) as runner:
            yield runner, lines


def ask_identity(address, **connection_args):
    """The scheduler's reply to the ``identity`` op over a comm of our own to ``address``
    (``connection_args``: the TLS context, as ``distributed.comm.connect`` takes it)."""
    async def ask():
        comm = await connect(address, timeout=REFUSAL_WAIT_S, **connection_args)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            await comm.close()

    return asyncio.run(asyncio.wait_for(ask(), REFUSAL_WAIT_S))


def test_our_client_runs_a_task_over_tls_and_logs_no_secret(sweep_cluster):
    runner, lines = sweep_cluster
    assert dict(runner.run(dask_tasks.square, [(3,)])) == {0: 9}
    assert runner.cluster.scheduler_address.startswith(f"tls://{LOOPBACK}:")
    assert any("over TLS with a certificate made for this sweep" in line for line in lines)
    assert not any("BEGIN" in line or "PRIVATE" in line for line in lines)


def test_an_outsider_without_our_certificate_is_refused(sweep_cluster):
    runner, _ = sweep_cluster
    address = runner.cluster.scheduler_address
    ours = runner.client.security
    # The control: the same probe with our certificate gets its answer.
    assert ask_identity(address, **ours.get_connection_args("client"))["type"] == "Scheduler"

    _, location = parse_address(address)
    with pytest.raises(OSError):   # plain TCP to the TLS listener: no handshake
        ask_identity(f"tcp://{location}")
    # An outsider that even trusts our certificate (it is sent in every handshake) but
    # presents none, or one of its own, is refused by the scheduler (CERT_REQUIRED).
    no_cert = ssl.create_default_context(cadata=ours.tls_ca_file)
    no_cert.check_hostname = False
    with pytest.raises(OSError):
        ask_identity(address, ssl_context=no_cert)
    theirs = Security.temporary()
    foreign = Security(require_encryption=True, tls_ca_file=ours.tls_ca_file,
                       tls_client_cert=theirs.tls_client_cert,
                       tls_client_key=theirs.tls_client_key)
    with pytest.raises(OSError):
        ask_identity(address, **foreign.get_connection_args("client"))
    # The attack of the issue: a plain Client, then run_on_scheduler; it never connects.
    with pytest.raises(OSError):
        Client(f"tcp://{location}", timeout=REFUSAL_WAIT_S, set_as_default=False)


def test_every_listening_socket_is_on_loopback(sweep_cluster):
    runner, _ = sweep_cluster
    workers = runner.client.scheduler_info(n_workers=-1)["workers"]
    addresses = list(workers) + [w["nanny"] for w in workers.values()]
    assert addresses and all(a.startswith(f"tls://{LOOPBACK}:") for a in addresses)
    here = psutil.Process()
    ours = [here, *here.children(recursive=True)]
    listening = [c.laddr for p in ours for c in p.net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN]
    # the scheduler, its HTTP server, the nanny, the worker and its HTTP server
    assert len(listening) >= 5
    assert {ip for ip, _ in listening} == {LOOPBACK}


@pytest.mark.parametrize("route", ["json/identity.json", "info/main/workers.html",
                                   "metrics", "health", "api/v1"])
def test_the_scheduler_http_server_serves_no_route_a_sweep_does_not_need(sweep_cluster,
                                                                          route):
    runner, _ = sweep_cluster
    port = runner.cluster.scheduler.http_server.port
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(f"http://{LOOPBACK}:{port}/{route}", timeout=REFUSAL_WAIT_S)
    assert refused.value.code == 404


def test_the_worker_http_servers_serve_nothing(sweep_cluster):
    runner, _ = sweep_cluster
    workers = runner.client.scheduler_info(n_workers=-1)["workers"].values()
    ports = [w["services"]["dashboard"] for w in workers]
    assert ports
    for port in ports:
        for route in ("health", "metrics", "statics/css/base.css"):
            with pytest.raises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(f"http://{LOOPBACK}:{port}/{route}",
                                       timeout=REFUSAL_WAIT_S)
            assert refused.value.code == 404


def test_a_scheduler_client_takes_its_certificate_from_the_dask_configuration(sweep_cluster):
    runner, _ = sweep_cluster
    ours = runner.client.security
    lines = []
    # Values with a newline are certificate text rather than file names (distributed's rule).
    with dask.config.set({"distributed.comm.tls.ca-file": ours.tls_ca_file,
                          "distributed.comm.tls.client.cert": ours.tls_client_cert,
                          "distributed.comm.tls.client.key": ours.tls_client_key,
                          "distributed.comm.require-encryption": True}):
        with ChunkRunner(scheduler=runner.cluster.scheduler_address,
                         log=lines.append) as theirs:
            assert dict(theirs.run(dask_tasks.square, [(4,)])) == {0: 16}
    assert not any("warning" in line for line in lines)


def test_a_tls_scheduler_without_a_client_certificate_is_a_clear_error():
    with pytest.raises(ArmsyncError, match=r"--scheduler 'tls://127\.0\.0\.1:1': a TLS "
                       r"address, so this client needs a certificate.*tls\.client\.cert"):
        with ChunkRunner(scheduler="tls://127.0.0.1:1", log=lambda line: None):
            pass


@pytest.mark.parametrize("address, scheme", [("tcp://10.0.0.5:8786", "tcp"),
                                             ("10.0.0.5:8786", "tcp"),
                                             ("ws://10.0.0.5:8786", "ws")])
def test_a_plain_scheduler_address_gets_one_warning_line(address, scheme):
    warning = plain_scheduler_warning(address)
    assert warning.count("\n") == 0
    assert f"--scheduler {address!r} is plain {scheme}://" in warning
    assert "accepts any client that can reach it" in warning
    assert "--tls-ca-file" in warning and 'docs/batch.md, "Security"' in warning


def test_a_tls_scheduler_address_gets_no_warning():
    assert plain_scheduler_warning("tls://10.0.0.5:8786") is None
    with dask.config.set({"distributed.comm.default-scheme": "tls"}):
        assert plain_scheduler_warning("10.0.0.5:8786") is None
