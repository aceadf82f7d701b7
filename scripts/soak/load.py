"""Checks under load: a script that asks for unbounded memory, a thousand event streams
on one running job while pollers measure status latency, and a burst of submissions."""

import http.client
import multiprocessing
import os
import selectors
import threading
import time
from collections import Counter

from harness import (HOST, MemoryWatch, cancel, connect, is_final, is_running, job, long_script, medium_script,
                     percentile, status_line, submit, submit_job, variable_copies_script, wait_for)

MAX_BODY = 1 << 20


def script_memory(ctx):
    """`set a <x's>` copied into 5,000 variables is refused with 413 or 422 while the
    server's peak memory stays under a bound, and work stops when the client hangs up."""
    name = "script-memory"
    bound_mb = ctx.knob("SOAK_RSS_BOUND_MB", 200)
    abort_mb = ctx.knob("SOAK_RSS_ABORT_MB", 1000)
    copies_bytes = len(variable_copies_script(0))
    scripts = [("564 KB", variable_copies_script(500_000)),
               ("1 MB", variable_copies_script(MAX_BODY - copies_bytes - 16))]
    server = ctx.server(name, {"--max-body": str(MAX_BODY)})
    problems, figures = [], []
    for label, script in scripts:
        if not server.alive():
            server.start()
        watch = MemoryWatch(server, abort_mb)
        started = time.monotonic()
        try:
            status = submit(server.port, script, timeout=30)[0]
        except OSError as e:
            status = type(e).__name__
        took = time.monotonic() - started
        watch.stop()
        peak_kb = server.status_kb("VmHWM") if server.alive() else watch.peak_kb
        if watch.killed:
            problems.append(f"{label}: resident memory passed {abort_mb} MB (server killed)")
            figures.append(f"{label}: killed at over {abort_mb} MB after {took:.1f} s")
            continue
        if status not in (413, 422):
            problems.append(f"{label} answered {status}, not 413 or 422")
        if peak_kb > bound_mb * 1024:
            problems.append(f"{label}: peak RSS {peak_kb / 1024:.0f} MB over {bound_mb} MB")
        figures.append(f"{label}: {status} in {took:.2f} s, peak RSS {peak_kb / 1024:.0f} MB")
    hang_up(ctx, server, scripts[-1][1], abort_mb, problems, figures)
    server.stop()
    ctx.results.verdict(name, problems, "; ".join(figures) + f" (bound {bound_mb} MB, --max-body {MAX_BODY})")


def hang_up(ctx, server, script, abort_mb, problems, figures):
    """Sends the script whole, hangs up half a second later, and measures the server's CPU
    2-4 s after that."""
    if not server.alive():
        server.start()
    watch = MemoryWatch(server, abort_mb)
    body = script.encode()
    s = connect(server.port)
    s.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: soak\r\nContent-Type: text/plain\r\n"
              + f"Content-Length: {len(body)}\r\n\r\n".encode() + body)
    # Long enough for the body to arrive and its parse to begin (a server that answers
    # sooner has nothing left to stop).
    s.settimeout(0.5)
    try:
        s.recv(1)
    except OSError:
        pass
    s.close()
    time.sleep(2)
    before = server.cpu_seconds()
    time.sleep(2)
    busy = (server.cpu_seconds() - before) / 2
    watch.stop()
    if watch.killed:
        problems.append(f"after the client hung up the work went on: resident memory passed {abort_mb} MB")
        figures.append("hung up mid-parse: the server kept parsing until killed")
    else:
        if busy > 0.2:
            problems.append(f"the server used {busy:.0%} of a core 2-4 s after the client hung up")
        figures.append(f"hung up mid-parse: {busy:.0%} of a core 2-4 s later")


def event_streams(ctx):
    """A thousand event streams on one running job, the stream limit answering 503 beyond
    it, while 16 pollers poll the job's status and two workers solve."""
    name = "event-streams"
    streams = ctx.knob("SOAK_STREAMS", 1000)
    extra = 20
    pollers = ctx.knob("SOAK_POLLERS", 16)
    poll_for = ctx.knob("SOAK_POLL_SECONDS", 10)
    target_ms = ctx.knob("SOAK_P99_MS", 20)
    flags = {"--workers": "2", "--max-event-streams": str(streams),
             "--max-connections": str(streams + extra + pollers + 100)}
    server = ctx.server(name, flags).start()
    # Forked before any stream is open, so no poller holds a copy of a stream's socket.
    pool = multiprocessing.get_context("fork").Pool(pollers)
    ids = [submit_job(server.port, long_script(ctx.root)) for _ in range(2)]
    for job_id in ids:
        wait_for(server.port, job_id, lambda j: is_running(j) or is_final(j), 30)
    path = f"/v1/jobs/{ids[0]}"
    request = f"GET {path}/events HTTP/1.1\r\nHost: soak\r\nAccept: text/event-stream\r\n\r\n".encode()
    sel = selectors.DefaultSelector()
    state = {}
    for _ in range(streams):
        open_stream(server.port, request, sel, state)
    read_streams(sel, state, until=time.monotonic() + 15, until_all_answered=True)
    answered = Counter(status_line(c["data"]) for c in state.values())
    over = over_limit(server.port, request, extra)

    work = pool.map_async(poll, [(server.port, path, poll_for)] * pollers)
    while not work.ready():
        read_streams(sel, state, until=time.monotonic() + 0.2)
    pool.close()
    results = work.get()
    pool.join()
    latencies = sorted(t for r in results for t in r[0])
    poll_errors = sum(r[1] for r in results)
    still = [job(server.port, i) for i in ids]
    for s in state:
        s.close()
    for job_id in ids:
        cancel(server.port, job_id)
    server.stop()

    open_left = sum(1 for c in state.values() if not c["closed"])
    events = sum(c["events"] for c in state.values())
    p50, p99 = percentile(latencies, 0.5) * 1e3, percentile(latencies, 0.99) * 1e3
    problems = []
    if answered[200] != streams:
        problems.append(f"{streams - answered[200]} of {streams} streams not answered 200 ({dict(answered)})")
    if open_left != streams:
        problems.append(f"{streams - open_left} streams closed while the job ran")
    if over.get(503, 0) != extra:
        problems.append(f"the {extra} streams beyond --max-event-streams {streams} got {dict(over)}, not 503")
    if not latencies or p99 > target_ms:
        problems.append(f"status poll p99 {p99:.1f} ms over {target_ms} ms")
    if poll_errors:
        problems.append(f"{poll_errors} polls failed")
    if not all(j and is_running(j) for j in still):
        problems.append("the two long jobs were not both running throughout")
    figures = (f"{streams} streams on one running job ({events} events received), {extra} beyond the limit got "
               f"{dict(over)}; {pollers} pollers, 2 workers solving: {len(latencies)} polls, p50 {p50:.1f} ms, "
               f"p99 {p99:.1f} ms, max {latencies[-1] * 1e3 if latencies else float('nan'):.1f} ms; "
               f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ctx.results.verdict(name, problems + server.missing_note("--max-event-streams"), figures)


def open_stream(port, request, sel, state):
    s = connect(port)
    s.sendall(request)
    s.setblocking(False)
    sel.register(s, selectors.EVENT_READ)
    state[s] = {"data": b"", "events": 0, "closed": False}


def read_streams(sel, state, until, until_all_answered=False):
    while time.monotonic() < until:
        if until_all_answered and all(b"\r\n\r\n" in c["data"] or c["closed"] for c in state.values()):
            return
        for key, _ in sel.select(timeout=max(0.0, min(0.2, until - time.monotonic()))):
            c = state[key.fileobj]
            try:
                data = key.fileobj.recv(65536)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                data = b""
            if data:
                # The response head, and a count of events rather than their bytes.
                c["data"] += data[:max(0, 4096 - len(c["data"]))]
                c["events"] += data.count(b"event:")
            else:
                c["closed"] = True
                sel.unregister(key.fileobj)


def over_limit(port, request, count):
    """Statuses of `count` more streams on the job, each read within 5 s."""
    seen = Counter()
    for _ in range(count):
        s = connect(port)
        try:
            s.sendall(request)
            data = b""
            deadline = time.monotonic() + 5
            while status_line(data) is None and time.monotonic() < deadline:
                chunk = s.recv(4096)
                if not chunk:
                    break
                data += chunk
            seen[status_line(data) or "no answer"] += 1
        except OSError as e:
            seen[type(e).__name__] += 1
        finally:
            s.close()
    return dict(seen)


def poll(args):
    """One poller (its own process): GET the job over one keep-alive connection for
    `seconds`, 10 ms apart; the latencies, and how many polls failed."""
    port, path, seconds = args
    latencies, errors = [], 0
    conn = http.client.HTTPConnection(HOST, port, timeout=10)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        started = time.perf_counter()
        try:
            conn.request("GET", path)
            r = conn.getresponse()
            r.read()
            if r.status != 200:
                errors += 1
            else:
                latencies.append(time.perf_counter() - started)
        except (OSError, http.client.HTTPException):
            errors += 1
            conn.close()
            conn = http.client.HTTPConnection(HOST, port, timeout=10)
        time.sleep(0.01)
    conn.close()
    return latencies, errors


def submit_burst(ctx):
    """2,000 submissions at once: only 202 and 429 (each 429 with Retry-After); no reset,
    no 5xx."""
    name = "submit-burst"
    total = ctx.knob("SOAK_BURST", 2000)
    threads = 32
    server = ctx.server(name, {"--workers": "2"}).start()
    script = medium_script(ctx.root).encode()
    statuses, errors = Counter(), Counter()
    no_retry_after = [0]
    lock = threading.Lock()

    def client(n):
        conn = http.client.HTTPConnection(HOST, server.port, timeout=30)
        for _ in range(n):
            try:
                conn.request("POST", "/v1/jobs", body=script, headers={"Content-Type": "text/plain"})
                r = conn.getresponse()
                r.read()
                with lock:
                    statuses[r.status] += 1
                    if r.status == 429 and not r.getheader("Retry-After"):
                        no_retry_after[0] += 1
            except (OSError, http.client.HTTPException) as e:
                with lock:
                    errors[type(e).__name__] += 1
                conn.close()
                conn = http.client.HTTPConnection(HOST, server.port, timeout=30)
        conn.close()

    started = time.monotonic()
    workers = [threading.Thread(target=client, args=(total // threads + (k < total % threads),))
               for k in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    took = time.monotonic() - started
    server.stop()
    problems = []
    others = {s: n for s, n in statuses.items() if s not in (202, 429)}
    if others:
        problems.append(f"answers other than 202 and 429: {others}")
    if no_retry_after[0]:
        problems.append(f"{no_retry_after[0]} 429s without Retry-After")
    if errors:
        problems.append(f"connection errors: {dict(errors)}")
    figures = (f"{total} submissions from {threads} clients in {took:.1f} s: {statuses[202]} x 202, "
               f"{statuses[429]} x 429 (Retry-After on all but {no_retry_after[0]}), "
               f"{sum(errors.values())} resets or errors, {sum(n for s, n in statuses.items() if s >= 500)} x 5xx")
    ctx.results.verdict(name, problems, figures)
