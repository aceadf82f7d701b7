"""Runs the soak checks against one gnrad binary and prints what held (see scripts/soak.sh).

    python3 scripts/soak/main.py BINARY [CHECK ...]
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time

sys.dont_write_bytecode = True  # no __pycache__ left in the repository

from connections import body_413, idle_connections, sigterm, slow_headers
from faults import bad_database, full_disk, kill_9
from harness import Binary, Results, Server, eprint
from load import event_streams, script_memory, submit_burst

CHECKS = [
    ("slow-headers", slow_headers),
    ("idle-connections", idle_connections),
    ("script-memory", script_memory),
    ("body-413", body_413),
    ("event-streams", event_streams),
    ("submit-burst", submit_burst),
    ("kill-9", kill_9),
    ("sigterm", sigterm),
    ("full-disk", full_disk),
    ("bad-database", bad_database),
]


class Context:
    """What a check needs: the binary, the repository, a scratch directory, the short
    timeouts every server gets, the knobs, and the results."""

    def __init__(self, binary, root, workdir, results):
        self.binary, self.root, self.workdir, self.results = binary, root, workdir, results
        self.header_timeout = self.knob("SOAK_HEADER_TIMEOUT", 2)
        self.idle_timeout = self.knob("SOAK_IDLE_TIMEOUT", 5)
        self.body_timeout = self.knob("SOAK_BODY_TIMEOUT", 5)
        self.shutdown_timeout = self.knob("SOAK_SHUTDOWN_TIMEOUT", 3)
        self.max_connections = self.knob("SOAK_MAX_CONNECTIONS", 200)
        self.servers = []
        self.mounts = []

    @staticmethod
    def knob(name, default):
        value = os.environ.get(name)
        return type(default)(value) if value else default

    def server(self, name, overrides=None, port=None, data=None):
        """A server (not started) with the short timeouts, `overrides` taking precedence."""
        flags = {
            "--workers": "2",
            "--header-timeout": str(self.header_timeout),
            "--idle-timeout": str(self.idle_timeout),
            "--body-timeout": str(self.body_timeout),
            "--shutdown-timeout": str(self.shutdown_timeout),
            "--max-connections": str(self.max_connections),
        }
        flags.update(overrides or {})
        args = [a for flag, value in flags.items() for a in (flag, value)]
        server = Server(self.binary, self.workdir, name, args, port=port, data=data)
        self.servers.append(server)
        return server

    def clean_up(self):
        for server in self.servers:
            server.kill9()
        for mount in self.mounts:
            subprocess.run(["umount", "-l", mount], capture_output=True)


def main(argv):
    if len(argv) < 2:
        eprint(__doc__)
        return 2
    binary = Binary(os.path.abspath(argv[1]))
    wanted = argv[2:]
    unknown = [w for w in wanted if w not in dict(CHECKS)]
    if unknown:
        eprint(f"unknown checks {unknown}; the checks are {', '.join(n for n, _ in CHECKS)}")
        return 2
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    workdir = tempfile.mkdtemp(prefix="gnrad-soak-")
    results = Results()
    ctx = Context(binary, root, workdir, results)
    missing = sorted({"--header-timeout", "--idle-timeout", "--body-timeout", "--shutdown-timeout",
                      "--max-connections", "--max-event-streams"} - binary.flags)
    print(f"soak: {binary.path}, scratch directory {workdir}", flush=True)
    if missing:
        print(f"soak: this gnrad has no {' '.join(missing)}; its servers run without them", flush=True)
    started = time.monotonic()
    try:
        for name, check in CHECKS:
            if wanted and name not in wanted:
                continue
            check_started = time.monotonic()
            try:
                check(ctx)
            except Exception as e:  # a check that cannot finish is a failure, not a crash
                results.failed(name, f"the check broke off: {type(e).__name__}: {e}")
            finally:
                for server in ctx.servers:
                    server.kill9()
                ctx.servers.clear()
            print(f"  .. {name} took {time.monotonic() - check_started:.0f} s", flush=True)
    finally:
        ctx.clean_up()
    took = time.monotonic() - started
    print(f"soak: {results.count('HELD')} held, {results.count('FAILED')} failed, "
          f"{results.count('SKIPPED')} skipped in {took:.0f} s", flush=True)
    for kind in ("HELD", "FAILED", "SKIPPED"):
        names = results.names(kind)
        if names:
            print(f"  {kind.lower()}: {', '.join(names)}", flush=True)
    keep_logs(workdir, everything=bool(os.environ.get("SOAK_KEEP")), logs=results.count("FAILED") > 0)
    return 1 if results.count("FAILED") else 0


def keep_logs(workdir, everything, logs):
    """Removes the scratch directory, or keeps it whole (SOAK_KEEP), or only the servers'
    logs (after a failure)."""
    if everything:
        print(f"soak: scratch directory kept: {workdir}", flush=True)
        return
    if not logs:
        shutil.rmtree(workdir, ignore_errors=True)
        return
    for entry in os.listdir(workdir):
        if not entry.endswith(".log"):
            shutil.rmtree(os.path.join(workdir, entry), ignore_errors=True)
    print(f"soak: servers' logs kept in {workdir}", flush=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
