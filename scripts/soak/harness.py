"""What every soak check uses: `gnrad serve` processes, small HTTP clients on the standard
library, the scripts the checks submit, and the record of what held."""

import http.client
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

HOST = "127.0.0.1"


def free_port():
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


# ---- results ------------------------------------------------------------------------


class Results:
    """One line per check: HELD, FAILED or SKIPPED, printed as it is known."""

    def __init__(self):
        self.lines = []

    def _add(self, kind, name, text):
        self.lines.append((kind, name, text))
        print(f"{kind} {name}: {text}", flush=True)

    def held(self, name, text):
        self._add("HELD", name, text)

    def failed(self, name, text):
        self._add("FAILED", name, text)

    def skipped(self, name, text):
        self._add("SKIPPED", name, text)

    def verdict(self, name, problems, figures):
        """HELD with the figures when nothing went wrong, else FAILED naming each problem."""
        if problems:
            self.failed(name, "; ".join(problems) + (f" ({figures})" if figures else ""))
        else:
            self.held(name, figures)

    def count(self, kind):
        return len(self.names(kind))

    def names(self, kind):
        return [name for k, name, _ in self.lines if k == kind]


# ---- the server ---------------------------------------------------------------------


class Binary:
    """The gnrad binary, and which `serve` flags it has (older builds lack some)."""

    def __init__(self, path):
        self.path = path
        help_text = subprocess.run([path, "serve", "--help"], capture_output=True, text=True, check=True).stdout
        self.flags = set(re.findall(r"--[a-z][a-z0-9-]*", help_text))

    def has(self, flag):
        return flag in self.flags


class Server:
    """One `gnrad serve` on its own port and data directory, its output in a log file."""

    def __init__(self, binary, workdir, name, flags, port=None, data=None):
        self.binary = binary
        self.name = name
        self.port = port or free_port()
        self.data = data or os.path.join(workdir, f"{name}-data")
        self.log_path = os.path.join(workdir, f"{name}.log")
        self.missing = [f for f in flags if f.startswith("--") and not binary.has(f)]
        self.args = drop_missing(binary, flags)
        self.proc = None
        self.starts = 0

    def argv(self):
        return [self.binary.path, "serve", "--addr", f"{HOST}:{self.port}", "--data", self.data, *self.args]

    def spawn(self):
        """Starts the process without waiting for it to answer."""
        log = open(self.log_path, "a")
        log.write(f"---- start {self.starts + 1}: {' '.join(self.argv())}\n")
        log.flush()
        env = dict(os.environ, RUST_LOG=os.environ.get("SOAK_RUST_LOG", "info"))
        env = {k: v for k, v in env.items() if not k.startswith("GNRAD_")}
        self.proc = subprocess.Popen(self.argv(), stdout=log, stderr=subprocess.STDOUT, env=env)
        log.close()
        self.starts += 1
        return self

    def start(self, within=15.0):
        """Starts the process and waits until /healthz answers."""
        self.spawn()
        deadline = time.monotonic() + within
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.name}: gnrad serve exited with {self.proc.returncode}: {self.log_tail()}")
            try:
                if get(self.port, "/healthz", timeout=1.0)[0] == 200:
                    return self
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"{self.name}: gnrad serve did not answer /healthz within {within:.0f} s")

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def status_kb(self, field):
        """A VmRSS / VmHWM figure of /proc/PID/status, in KiB (0 once the process is gone)."""
        try:
            with open(f"/proc/{self.pid}/status") as f:
                for line in f:
                    if line.startswith(field + ":"):
                        return int(line.split()[1])
        except (OSError, ValueError):
            pass
        return 0

    def cpu_seconds(self):
        """User plus system CPU time of the whole process (every thread)."""
        try:
            with open(f"/proc/{self.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return 0.0

    def kill9(self):
        if self.alive():
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait()

    def stop(self, within=10.0):
        """SIGTERM, then SIGKILL if it is still running after `within` seconds."""
        if not self.alive():
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=within)
        except subprocess.TimeoutExpired:
            self.kill9()

    def missing_note(self, *flags):
        """A problem to report when the binary lacks flags the check relies on."""
        missing = [f for f in flags if f in self.missing]
        return [f"this gnrad has no {', '.join(missing)}"] if missing else []

    def log_text(self):
        try:
            with open(self.log_path, errors="replace") as f:
                return f.read()
        except OSError:
            return ""

    def log_tail(self, lines=3):
        return " | ".join(self.log_text().strip().splitlines()[-lines:])


def drop_missing(binary, flags):
    """`flags` without the options (and their values) this binary does not know."""
    out, skip = [], False
    for arg in flags:
        if skip:
            skip = False
            continue
        if arg.startswith("--") and not binary.has(arg):
            skip = True
            continue
        out.append(arg)
    return out


class MemoryWatch:
    """Kills the server with SIGKILL once its resident memory passes `abort_mb`, so a check
    that finds unbounded memory cannot take the machine; remembers the largest RSS seen."""

    def __init__(self, server, abort_mb):
        self.server, self.abort_kb = server, abort_mb * 1024
        self.peak_kb, self.killed = 0, False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set() and self.server.alive():
            rss = self.server.status_kb("VmRSS")
            self.peak_kb = max(self.peak_kb, rss)
            if rss > self.abort_kb:
                self.killed = True
                self.server.kill9()
                return
            time.sleep(0.02)

    def stop(self):
        self._stop.set()
        self._thread.join()


# ---- HTTP clients -------------------------------------------------------------------


def request(port, method, path, body=None, headers=None, timeout=10.0):
    """One request on a new connection: (status, headers with lower-case names, body)."""
    conn = http.client.HTTPConnection(HOST, port, timeout=timeout)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        r = conn.getresponse()
        data = r.read()
        return r.status, {k.lower(): v for k, v in r.getheaders()}, data
    finally:
        conn.close()


def get(port, path, timeout=10.0):
    return request(port, "GET", path, timeout=timeout)


def submit(port, script, timeout=30.0):
    """POSTs a script: (status, headers, body)."""
    return request(port, "POST", "/v1/jobs", body=script.encode(), headers={"Content-Type": "text/plain"},
                   timeout=timeout)


def submit_job(port, script):
    """POSTs a script that must be accepted; the job's id."""
    status, _, body = submit(port, script)
    if status != 202:
        raise RuntimeError(f"submission answered {status}: {body[:200]!r}")
    return json.loads(body)["id"]


def job(port, job_id, timeout=10.0):
    """The job's JSON, or None when it is not found."""
    status, _, body = get(port, f"/v1/jobs/{job_id}", timeout=timeout)
    if status == 404:
        return None
    if status != 200:
        raise RuntimeError(f"GET job answered {status}: {body[:200]!r}")
    return json.loads(body)


def cancel(port, job_id):
    try:
        request(port, "POST", f"/v1/jobs/{job_id}/cancel", timeout=5.0)
    except OSError:
        pass


def wait_for(port, job_id, done, within):
    """Polls the job until `done(job)`; the last job seen (None if never found)."""
    deadline = time.monotonic() + within
    last = None
    while True:
        try:
            last = job(port, job_id)
        except (OSError, RuntimeError, ValueError):
            pass
        if last is not None and done(last):
            return last
        if time.monotonic() > deadline:
            return last
        time.sleep(0.1)


FINAL = ("succeeded", "failed", "canceled")


def is_final(j):
    return j["status"] in FINAL


def is_running(j):
    return j["status"] == "running"


def connect(port, timeout=5.0):
    s = socket.create_connection((HOST, port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def closed_by_peer(sock):
    """True once the server has closed (or reset) the connection; never blocks."""
    try:
        sock.setblocking(False)
        while True:
            data = sock.recv(65536)
            if not data:
                return True
    except (BlockingIOError, InterruptedError):
        return False
    except OSError:
        return True


def status_line(data):
    """The status code of the first response in `data`, or None."""
    m = re.match(rb"HTTP/1\.[01] (\d{3})", data)
    return int(m.group(1)) if m else None


def percentile(sorted_values, p):
    if not sorted_values:
        return float("nan")
    return sorted_values[min(len(sorted_values) - 1, round((len(sorted_values) - 1) * p))]


# ---- scripts ------------------------------------------------------------------------


def scene(root, name):
    with open(os.path.join(root, "scenes", name)) as f:
        return f.read()


def quick_script(root):
    """The two-patch scene, solved and rendered in a few milliseconds."""
    return scene(root, "twopatch.gn")


def medium_script(root):
    """The Cornell box as it ships: about a second to solve and render."""
    return scene(root, "cornell.gn")


def long_script(root):
    """A Cornell box of 8,508 patches with a threshold it does not reach in minutes."""
    text = scene(root, "cornell.gn")
    return text.replace("set walls 16", "set walls 40").replace("threshold 0.01", "threshold 1e-12 mesh fixed")


def variable_copies_script(value_bytes):
    """`set a <value_bytes x's>` then `set b0 $a` ... `set b4999 $a`: each line is short,
    but the copies together hold 5,000 times the value."""
    copies = "".join(f"set b{i} $a\n" for i in range(5000))
    return f"set a {'x' * value_bytes}\n{copies}"


def eprint(*args):
    print(*args, file=sys.stderr, flush=True)
