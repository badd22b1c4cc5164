"""Zenoh's own log for a session that accepts logins: every refusal kept, nothing else of note.

Zenoh reports a refused login (unknown user, wrong password, no credentials) at debug level and
an access-control refusal at trace level, and the trace level of the access-control code also
writes a line for every *allowed* message: hundreds a second on a robot. So the hub's zenoh log
goes, through a pipe, to a small child process (:class:`RefusalFilter`) that keeps the refusals,
says who was refused, and passes everything else on to the real standard output. Zenoh writes
its log to file descriptor 1 from its own threads, outside Python, so the pipe is the one place
where the lines can be sorted; a child process (rather than a thread) keeps that sorting off the
control loop's interpreter.

``RUST_LOG`` still overrides the filter, as zenoh documents.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys

import zenoh

REFUSALS = (
    "zenoh_transport::unicast::establishment::accept=debug",
    "zenoh::net::routing::interceptor::access_control=trace",
)
"""Where zenoh reports refused logins and refused messages."""
HUB_FILTER = ",".join(("error", *REFUSALS))

_ANSI = re.compile(rb"\x1b\[[0-9;]*m")
_THREAD = re.compile(rb"ThreadId\((\d+)\)")
_CACHING = re.compile(rb"ACL \((?:ingress|egress)\): caching permissions for `([^`]*)`")
_DECISION = re.compile(
    rb"(?P<cached>Using cached result: )?(?P<zid>[0-9a-f]+)(?: on (?P<subject>\S+))? "
    rb"is (?P<verdict>authorized|unauthorized) to (?P<action>.+?) on (?P<key>\S+)\s*$"
)
_USERNAME = re.compile(rb"Username\(([^)]*)\)")
_ACCEPTED = re.compile(rb"establishment::accept: New transport link accepted")
"""A login that succeeded: at the same level as a refused one, and not one."""
REPEAT_EVERY = 100
"""A refusal repeated (a flood) is written once, then once every this many times."""


class RefusalFilter:
    """Turns zenoh's log lines into what a person needs: refusals, once each, with who was refused.

    Zenoh decides every key's permissions once, when the key is first seen ("caching
    permissions"), logging a line for each kind of message whether or not one is ever sent; those
    lines are not refusals, but they tell which user a session id belongs to. A refusal proper is
    a decision outside such a block, or a cached decision applied to a message that arrived.
    """

    def __init__(self) -> None:
        self.users: dict[bytes, bytes] = {}
        self.caching: dict[bytes, bytes] = {}  # thread -> key whose permissions it is computing
        self.seen: dict[tuple[bytes, bytes, bytes], int] = {}

    def line(self, raw: bytes) -> bytes | None:
        """The line to write for ``raw`` (None: nothing)."""
        text = _ANSI.sub(b"", raw)
        if _ACCEPTED.search(text):
            return None
        thread_match = _THREAD.search(text)
        thread = thread_match.group(1) if thread_match else b""
        caching = _CACHING.search(text)
        if caching:
            self.caching[thread] = caching.group(1)
            return None
        decision = _DECISION.search(text)
        if decision is None:
            self.caching.pop(thread, None)
            return text
        zid, key = decision["zid"], decision["key"]
        if decision["subject"]:
            user = _USERNAME.search(decision["subject"])
            self.users[zid] = user.group(1) if user else decision["subject"]
        in_cache_block = not decision["cached"] and self.caching.get(thread) == key
        if not in_cache_block:
            self.caching.pop(thread, None)
        if decision["verdict"] == b"authorized" or in_cache_block:
            return None
        who = self.users.get(zid, b"session " + zid)
        event = (who, decision["action"], key)
        count = self.seen[event] = self.seen.get(event, 0) + 1
        if count > 1 and count % REPEAT_EVERY:
            return None
        stamp = text.split(b" ", 1)[0]
        times = b"" if count == 1 else b" (%d times so far)" % count
        return b"%s zenoh REFUSED %s: %s on %s%s\n" % (
            stamp,
            who,
            decision["action"],
            key,
            times,
        )


def accepts_logins(config: zenoh.Config) -> bool:
    """Whether this session checks logins or enforces an access-control list (a hub)."""

    def value(key: str) -> object:
        try:
            return config.get_json(key)
        except zenoh.ZError:
            return None

    return value("access_control/enabled") == "true" or value(
        "transport/auth/usrpwd/dictionary_file"
    ) not in (None, "null")


def start_refusal_log() -> subprocess.Popen[bytes]:
    """Send zenoh's log through the filter child; call once, before the first session opens."""
    real_stdout = os.dup(1)
    try:
        child = subprocess.Popen(
            [sys.executable, "-m", __name__], stdin=subprocess.PIPE, stdout=real_stdout
        )
    finally:
        os.close(real_stdout)
    assert child.stdin is not None
    sys.stdout.flush()
    os.dup2(child.stdin.fileno(), 1)
    child.stdin.close()
    zenoh.init_log_from_env_or(HUB_FILTER)
    return child


def _filter() -> None:
    """The child: copy standard input to standard output through a :class:`RefusalFilter`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the parent, which then closes us
    os.nice(10)
    out = sys.stdout.buffer
    refusals = RefusalFilter()
    for raw in sys.stdin.buffer:
        line = refusals.line(raw)
        if line is not None:
            out.write(line)
            out.flush()


if __name__ == "__main__":
    _filter()
