"""Checks of faults: kill -9 mid-solve again and again, a full disk, and a database that
is corrupt, removed or truncated."""

import errno
import json
import os
import re
import subprocess
import time
from collections import Counter

from harness import (cancel, get, is_final, is_running, long_script, medium_script, quick_script, request, submit,
                     submit_job, wait_for)


def kill_9(ctx):
    """Jobs survive kill -9 mid-solve, restart after restart on the same data directory,
    and end in a final state; the job killed in every run it gets fails after
    --max-attempts."""
    name = "kill-9"
    kills = ctx.knob("SOAK_KILLS", 5)
    max_attempts = 3
    server = ctx.server(name, {"--workers": "2", "--max-attempts": str(max_attempts)}).start()
    crasher = submit_job(server.port, long_script(ctx.root))
    others = [submit_job(server.port, medium_script(ctx.root)) for _ in range(6)]
    attempts = 0
    for cycle in range(kills):
        if cycle:
            server.start()
        seen = wait_for(server.port, crasher, lambda j: is_final(j) or (is_running(j) and j["attempts"] > attempts), 20)
        if seen is not None and is_running(seen):
            attempts = seen["attempts"]
        time.sleep(1.0)
        server.kill9()
    server.start()
    crashed = wait_for(server.port, crasher, is_final, 10)
    if crashed is not None and not is_final(crashed):
        cancel(server.port, crasher)
    ends = {i: wait_for(server.port, i, is_final, 60) for i in others}
    server.stop()

    problems = []
    lost = [i for i, j in ends.items() if j is None]
    if crashed is None:
        lost.append(crasher)
    if lost:
        problems.append(f"{len(lost)} jobs gone after the restarts")
    unfinished = [j for j in ends.values() if j is not None and not is_final(j)]
    if unfinished:
        problems.append(f"{len(unfinished)} jobs not final 60 s after the last restart")
    statuses = Counter(j["status"] for j in ends.values() if j is not None)
    if crashed is None:
        crash_text = "gone"
    else:
        code = (crashed.get("error") or {}).get("code")
        crash_text = f"{crashed['status']} after {crashed['attempts']} attempts" + (f" ({code})" if code else "")
        if crashed["status"] != "failed" or crashed["attempts"] > max_attempts:
            problems.append(f"the job killed in every run is {crash_text}, --max-attempts {max_attempts}")
    ended = ", ".join(f"{n} {status}" for status, n in statuses.most_common())
    figures = (f"{kills} x kill -9 mid-solve and restart: {len(ends) - len(lost)} of {len(ends)} other jobs there "
               f"({ended}); the job killed in every run: {crash_text}")
    ctx.results.verdict(name, problems, figures)


def full_disk(ctx):
    """On a small tmpfs (64 MB) filled to the last byte: /readyz 503 and /healthz 200,
    submissions 503 with Retry-After, DELETE of a finished job works, the log does not
    repeat itself; after the space is freed, everything recovers."""
    name = "full-disk"
    repeats_bound = ctx.knob("SOAK_LOG_REPEATS", 5)
    full_for = ctx.knob("SOAK_FULL_SECONDS", 10)
    mount = os.path.join(ctx.workdir, "full-disk-mount")
    os.makedirs(mount, exist_ok=True)
    size = f"size={ctx.knob('SOAK_TMPFS_MB', 64)}m"
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", size, "tmpfs", mount], capture_output=True, text=True)
    if r.returncode != 0:
        ctx.results.skipped(name, f"cannot mount a tmpfs ({(r.stderr or r.stdout).strip() or 'mount failed'})")
        return
    ctx.mounts.append(mount)
    server = ctx.server(name, {"--workers": "2"}, data=os.path.join(mount, "data")).start()
    problems, figures = [], []
    try:
        while_full(ctx, server, mount, full_for, repeats_bound, problems, figures)
    finally:
        server.stop()
        subprocess.run(["umount", mount], capture_output=True)
        ctx.mounts.remove(mount)
    ctx.results.verdict(name, problems, "; ".join(figures))


def while_full(ctx, server, mount, full_for, repeats_bound, problems, figures):
    port = server.port
    finished = submit_job(port, quick_script(ctx.root))
    if (wait_for(port, finished, is_final, 20) or {}).get("status") != "succeeded":
        problems.append("the job submitted before filling the disk did not succeed")
    # A job running as the disk fills: its progress and heartbeats cannot be stored.
    running = submit_job(port, long_script(ctx.root))
    wait_for(port, running, lambda j: is_running(j) or is_final(j), 20)
    log_start = len(server.log_text())
    filled = fill(os.path.join(mount, "fill"))
    full_since = time.monotonic()
    answers = Counter()
    for _ in range(30):
        status, headers, _ = submit(port, medium_script(ctx.root))
        answers[status if status != 503 or "retry-after" in headers else "503 without Retry-After"] += 1
        if status == 503:
            break
    if answers[503] == 0:
        problems.append(f"no submission refused with 503 + Retry-After while full: {dict(answers)}")
    elif set(answers) - {202, 503}:
        problems.append(f"submissions while full answered {dict(answers)}")
    deleted = request(port, "DELETE", f"/v1/jobs/{finished}")[0]
    if deleted != 204:
        problems.append(f"DELETE of a finished job answered {deleted} while full")
    ready, health = Counter(), Counter()
    while time.monotonic() - full_since < full_for:
        ready[probe(port, "/readyz")] += 1
        health[probe(port, "/healthz")] += 1
        time.sleep(1)
    if set(ready) != {503}:
        problems.append(f"/readyz while full: {dict(ready)}, not 503")
    if set(health) != {200}:
        problems.append(f"/healthz while full: {dict(health)}, not 200")
    repeated, times = most_repeated_warning(server.log_text()[log_start:])
    if times > repeats_bound:
        problems.append(f"the log repeated `{repeated}` {times} times in {full_for} s full")
    figures.append(f"filled with {filled >> 20} MiB, a job running: submissions {dict(answers)}, "
                   f"DELETE {deleted}, /readyz {dict(ready)}, /healthz {dict(health)}, "
                   f"most repeated warning x {times}")
    os.remove(os.path.join(mount, "fill"))
    recover(ctx, port, problems, figures)
    cancel(port, running)


def recover(ctx, port, problems, figures):
    """After the space is freed: /readyz 200, submissions accepted, and a new job solved."""
    freed = time.monotonic()
    ready_after = accepted_after = accepted = None
    while time.monotonic() - freed < 15 and (ready_after is None or accepted is None):
        if ready_after is None and probe(port, "/readyz") == 200:
            ready_after = time.monotonic() - freed
        if accepted is None:
            status, _, body = submit(port, quick_script(ctx.root))
            if status == 202:
                accepted, accepted_after = json.loads(body)["id"], time.monotonic() - freed
        time.sleep(0.5)
    done = wait_for(port, accepted, is_final, 30) if accepted else None
    if ready_after is None:
        problems.append("/readyz not 200 within 15 s of freeing the space")
    if accepted is None:
        problems.append("no submission accepted within 15 s of freeing the space")
    elif (done or {}).get("status") != "succeeded":
        problems.append(f"a job submitted after freeing the space ended {(done or {}).get('status')}")
    ready_text = f"{ready_after:.1f} s" if ready_after is not None else "never"
    accepted_text = f"{accepted_after:.1f} s" if accepted_after is not None else "never"
    figures.append(f"space freed: ready after {ready_text}, accepting after {accepted_text}, "
                   f"a new job {(done or {}).get('status')}")


def fill(path):
    """Writes zeros to `path` until the file system is full; the bytes written."""
    written = 0
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        for size in (1 << 20, 4096, 512):
            block = bytes(size)
            while True:
                try:
                    written += os.write(fd, block)
                except OSError as e:
                    if e.errno != errno.ENOSPC:
                        raise
                    break
    finally:
        os.close(fd)
    return written


def probe(port, path):
    try:
        return get(port, path, timeout=3)[0]
    except OSError as e:
        return type(e).__name__


def most_repeated_warning(log):
    """The server's WARN or ERROR message logged most often (numbers and ids blanked), and
    its count."""
    messages = Counter()
    for line in log.splitlines():
        # Request logs (tower_http's) follow the traffic; the server's own warnings should not.
        if (" WARN " not in line and " ERROR " not in line) or "tower_http::trace" in line:
            continue
        text = re.sub(r"^\S+\s+", "", line)
        text = re.sub(r"[0-9a-f]{8}-[0-9a-f-]{27}", "ID", text)
        messages[re.sub(r"\d+", "N", text)] += 1
    if not messages:
        return "", 0
    text, times = messages.most_common(1)[0]
    return text[:120], times


def bad_database(ctx):
    """`gnrad serve` refuses to start, saying why, on a corrupt database file, and on a data
    directory used before whose database was removed or truncated."""
    name = "bad-database"
    problems, figures = [], []
    for label, damage in (("corrupt", corrupt), ("removed", remove), ("truncated", truncate)):
        data = used_data_dir(ctx, f"{name}-{label}")
        damage(os.path.join(data, "gnrad.sqlite3"))
        refusal(ctx, f"{name}-{label}", label, data, problems, figures)
    ctx.results.verdict(name, problems, "; ".join(figures))


def used_data_dir(ctx, name):
    """A data directory after a clean run of three small jobs."""
    server = ctx.server(name, {"--workers": "1"}).start()
    ids = [submit_job(server.port, quick_script(ctx.root)) for _ in range(3)]
    for i in ids:
        wait_for(server.port, i, is_final, 20)
    server.stop()
    return server.data


def corrupt(path):
    """Garbage over the file's second half, its header left whole."""
    size = os.path.getsize(path)
    with open(path, "r+b") as f:
        f.seek(max(4096, size // 2))
        f.write(bytes([0xA5]) * max(8192, size // 4))


def remove(path):
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(path + suffix):
            os.remove(path + suffix)


def truncate(path):
    remove(path)
    open(path, "w").close()


def refusal(ctx, name, label, data, problems, figures):
    """Starts a server on the damaged `data`: it must exit non-zero, naming the database."""
    server = ctx.server(f"{name}-again", data=data)
    server.spawn()
    deadline = time.monotonic() + 10
    while server.proc.poll() is None and time.monotonic() < deadline:
        if probe(server.port, "/healthz") == 200:
            listed = probe(server.port, "/v1/jobs")
            server.kill9()
            problems.append(f"{label} database: gnrad serve started (/healthz 200, /v1/jobs {listed})")
            return
        time.sleep(0.1)
    if server.proc.poll() is None:
        server.kill9()
        problems.append(f"{label} database: gnrad serve neither served nor exited within 10 s")
        return
    code = server.proc.returncode
    said = [line for line in server.log_text().splitlines()
            if line.strip() and " INFO " not in line and not line.startswith("----")]
    message = " ".join(said)[:200]
    if code == 0:
        problems.append(f"{label} database: gnrad serve exited 0")
    elif data not in message and "gnrad.sqlite3" not in message:
        problems.append(f"{label} database: the message does not name the database: {message!r}")
    figures.append(f"{label}: refused (exit {code}): {message}")
