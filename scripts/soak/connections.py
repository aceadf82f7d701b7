"""Checks of the connection layer: slow header senders, more idle connections than the
limit, a client that writes an over-limit body before reading, and shutdown while a
request is half sent."""

import http.client
import selectors
import signal
import subprocess
import time
from collections import Counter

from harness import (HOST, cancel, closed_by_peer, connect, get, is_final, is_running, long_script, percentile,
                     status_line, submit_job, wait_for)


def slow_headers(ctx):
    """Clients sending their headers one byte a second are closed by the header timeout,
    while /healthz keeps answering new connections."""
    name = "slow-headers"
    count = ctx.knob("SOAK_SLOW_CLIENTS", 20)
    limit = ctx.header_timeout
    server = ctx.server(name).start()
    payload = b"GET /healthz HTTP/1.1\r\nHost: soak\r\nX-Slow: " + b"a" * 1000
    socks = [connect(server.port) for _ in range(count)]
    opened = time.monotonic()
    closed_after = {}
    probes = []
    sel = selectors.DefaultSelector()
    for s in socks:
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    deadline = opened + limit + 6
    sent = 0
    while time.monotonic() < deadline and len(closed_after) < count:
        for s in socks:
            if s in closed_after:
                continue
            try:
                s.send(payload[sent:sent + 1])
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                mark_closed(sel, s, closed_after, opened)
        sent += 1
        started = time.monotonic()
        try:
            status = get(server.port, "/healthz", timeout=2.0)[0]
        except OSError as e:
            status = type(e).__name__
        probes.append((status, time.monotonic() - started))
        tick = started + 1.0
        while time.monotonic() < tick and len(closed_after) < count:
            for key, _ in sel.select(timeout=max(0.0, tick - time.monotonic())):
                if closed_by_peer(key.fileobj):
                    mark_closed(sel, key.fileobj, closed_after, opened)
    for s in socks:
        s.close()
    server.stop()

    problems = []
    times = sorted(closed_after.values())
    if len(times) < count:
        problems.append(f"{count - len(times)} of {count} slow clients still open after {deadline - opened:.0f} s")
    late = [t for t in times if t > limit + 3]
    if late:
        problems.append(f"{len(late)} closed later than {limit + 3:.0f} s (header timeout {limit:g} s + 3)")
    bad = [p for p in probes if p[0] != 200 or p[1] > 1.0]
    if bad:
        problems.append(f"/healthz failed or slow meanwhile {len(bad)} of {len(probes)} times: {bad[:3]}")
    closed = f"{len(times)} of {count} closed after {times[0]:.1f}-{times[-1]:.1f} s" if times else "none closed"
    worst = max(p[1] for p in probes) * 1e3 if probes else float("nan")
    figures = (f"{count} clients sending a header byte a second: {closed} (--header-timeout {limit:g}); "
               f"/healthz answered {len(probes) - len(bad)} of {len(probes)} meanwhile, slowest {worst:.1f} ms")
    ctx.results.verdict(name, problems + server.missing_note("--header-timeout"), figures)


def mark_closed(sel, sock, closed_after, opened):
    if sock not in closed_after:
        closed_after[sock] = time.monotonic() - opened
        try:
            sel.unregister(sock)
        except (KeyError, ValueError):
            pass


def idle_connections(ctx):
    """More keep-alive connections than --max-connections: at most the limit stay open
    (the others refused, or closed to make room), /healthz answers a new connection
    within a bound, and the idle ones are closed after the idle timeout."""
    name = "idle-connections"
    limit = ctx.max_connections
    count = ctx.knob("SOAK_IDLE_CONNECTIONS", limit + 100)
    idle = ctx.idle_timeout
    server = ctx.server(name).start()
    request = b"GET /healthz HTTP/1.1\r\nHost: soak\r\n\r\n"
    sel = selectors.DefaultSelector()
    conns = {}
    refused_at_connect = 0
    for _ in range(count):
        try:
            s = connect(server.port, timeout=2.0)
            s.sendall(request)
        except OSError:
            refused_at_connect += 1
            continue
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        conns[s] = {"data": b"", "answered": None, "closed": None}
    started = time.monotonic()
    pump(sel, conns, until=started + 1.0)
    first = Counter(classify(c) for c in conns.values())
    held = first["held"]
    survivors = [c for c in conns.values() if c["closed"] is None and c["answered"] is not None]

    probe_bound = idle + 3
    probe = None
    probe_started = time.monotonic()
    while time.monotonic() - probe_started < probe_bound:
        t = time.monotonic()
        try:
            if get(server.port, "/healthz", timeout=1.0)[0] == 200:
                probe = time.monotonic() - t
                break
        except OSError:
            pass
        pump(sel, conns, until=time.monotonic() + 0.2)
    probe_after = time.monotonic() - probe_started

    deadline = started + 2 * idle + ctx.header_timeout + 4
    pump(sel, conns, until=deadline, stop_when_all_closed=True)
    for s in conns:
        s.close()
    server.stop()

    open_left = sum(1 for c in conns.values() if c["closed"] is None)
    idle_for = sorted(c["closed"] - c["answered"] for c in survivors if c["closed"] is not None)
    problems = []
    if held > limit:
        problems.append(f"{held} of {count} connections held open at once (--max-connections {limit})")
    if probe is None:
        problems.append(f"/healthz on a new connection not answered within {probe_bound:g} s")
    if open_left:
        problems.append(f"{open_left} of {len(conns)} connections still open after {deadline - started:.0f} s")
    closes = (f"the {len(survivors)} left open closed after {percentile(idle_for, 0.5):.1f} s idle "
              f"(median; at most {idle_for[-1]:.1f} s)" if idle_for else "none closed")
    probe_text = f"{probe_after:.1f} s" if probe is not None else "never"
    figures = (f"{count} keep-alive connections: after 1 s {held} open and served, "
               f"{first['closed'] + refused_at_connect} closed by the server, {first['refused']} refused "
               f"open, {first['waiting']} waiting for an answer "
               f"(--max-connections {limit}); /healthz answered a new connection after {probe_text}; "
               f"{closes} (--idle-timeout {idle:g})")
    ctx.results.verdict(name, problems + server.missing_note("--max-connections", "--idle-timeout"), figures)


def pump(sel, conns, until, stop_when_all_closed=False):
    """Reads whatever the server sends until `until`, noting answers and closes."""
    while True:
        remaining = until - time.monotonic()
        if remaining <= 0:
            return
        if stop_when_all_closed and all(c["closed"] is not None for c in conns.values()):
            return
        for key, _ in sel.select(timeout=min(remaining, 0.5)):
            s, c = key.fileobj, conns[key.fileobj]
            try:
                data = s.recv(65536)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                data = b""
            now = time.monotonic()
            if data:
                c["data"] += data
                if c["answered"] is None and status_line(c["data"]) is not None:
                    c["answered"] = now
            else:
                c["closed"] = now
                sel.unregister(s)


def classify(c):
    status = status_line(c["data"])
    if c["closed"] is not None:
        return "closed"
    if status == 200:
        return "held"
    return "refused" if status is not None else "waiting"


def body_413(ctx):
    """A client that writes a whole 8 MiB body before reading (as urllib and requests do)
    reads the 413, ten times out of ten."""
    name = "body-413"
    tries = ctx.knob("SOAK_413_TRIES", 10)
    server = ctx.server(name).start()
    body = b"x" * (8 << 20)
    outcomes = Counter()
    for _ in range(tries):
        conn = http.client.HTTPConnection(HOST, server.port, timeout=15)
        try:
            conn.request("POST", "/v1/jobs", body=body, headers={"Content-Type": "text/plain"})
            r = conn.getresponse()
            r.read()
            outcomes[str(r.status)] += 1
        except BrokenPipeError:
            outcomes["broken pipe"] += 1
        except ConnectionResetError:
            outcomes["connection reset"] += 1
        except OSError as e:
            outcomes[type(e).__name__] += 1
        finally:
            conn.close()
    server.stop()
    text = ", ".join(f"{n} x {k}" for k, n in outcomes.most_common())
    problems = [] if outcomes["413"] == tries else [f"{tries - outcomes['413']} of {tries} did not read a 413"]
    ctx.results.verdict(name, problems, f"{tries} POSTs of 8 MiB written before reading: {text}")


def sigterm(ctx):
    """SIGTERM with half-sent requests held open: the server exits within the shutdown
    deadline (plus a margin), and its running job is queued again after a restart."""
    name = "sigterm"
    deadline = ctx.shutdown_timeout
    margin = ctx.knob("SOAK_SHUTDOWN_MARGIN", 4)
    # Long read timeouts, so only the shutdown deadline can end the held connections.
    slow = {"--header-timeout": "600", "--body-timeout": "600", "--idle-timeout": "600", "--workers": "1"}
    server = ctx.server(name, slow).start()
    job_id = submit_job(server.port, long_script(ctx.root))
    running = wait_for(server.port, job_id, lambda j: is_running(j) or is_final(j), 30)
    held = []
    head = connect(server.port)
    head.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: soak\r\nContent-Type: text/plain\r\nContent-Le")
    held.append(head)
    body = connect(server.port)
    body.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: soak\r\nContent-Type: text/plain\r\n"
                 b"Content-Length: 100000\r\n\r\nset a 1\n")
    held.append(body)
    time.sleep(0.5)
    sent = time.monotonic()
    server.proc.send_signal(signal.SIGTERM)
    problems = []
    try:
        server.proc.wait(timeout=deadline + margin)
        exit_text = f"exited {time.monotonic() - sent:.1f} s after SIGTERM"
    except subprocess.TimeoutExpired:
        problems.append(f"still running {deadline + margin:g} s after SIGTERM (--shutdown-timeout {deadline:g})")
        for s in held:
            s.close()
        held = []
        try:
            server.proc.wait(timeout=5)
            exit_text = f"exited only when the clients hung up, {time.monotonic() - sent:.1f} s after SIGTERM"
        except subprocess.TimeoutExpired:
            server.kill9()
            exit_text = "killed with SIGKILL"
    for s in held:
        s.close()
    if running is None or not is_running(running):
        problems.append(f"the long job was not running before SIGTERM ({running and running['status']})")
    server.start()
    after = wait_for(server.port, job_id, lambda j: True, 5)
    if after is None:
        problems.append("the running job is gone after the restart")
        requeued = "gone"
    else:
        requeued = f"{after['status']}, attempt {after['attempts']}"
        if after["status"] not in ("queued", "running"):
            problems.append(f"the interrupted job is {after['status']} after the restart, not queued again")
    cancel(server.port, job_id)
    server.stop()
    figures = (f"with a half-sent header and a half-sent body open, {exit_text} "
               f"(--shutdown-timeout {deadline:g}); the running job after a restart: {requeued}")
    ctx.results.verdict(name, problems + server.missing_note("--shutdown-timeout"), figures)

