"""Limits on guessing: logins and pairing codes, and the bounded pool that hashes passwords.

Everything here is **in memory, per service process**: one ``navstudy serve`` process is what a
lab runs. Several workers would each keep their own counts (an attacker would get N times the
attempts), and a restart forgets them.

- :class:`Backoff` counts failures per key (a client address, an account name, a pairing
  client) and, from ``threshold`` failures on, locks the key for ``base_s * 2**k`` seconds
  (capped); a success resets an account's count. A locked key is refused (429, ``Retry-After``)
  before any password is hashed, so the right password is refused too until the lock ends.
- :class:`HashPool` runs argon2 in its own few threads, never in the shared AnyIO pool that
  serves every other request; at most ``max_waiting`` hashes wait, a flood beyond that is
  refused at once (429) instead of queueing.

Settings (environment, read once at import): ``NAVSTUDY_LOGIN_ACCOUNT_FAILURES`` (5),
``NAVSTUDY_LOGIN_ADDRESS_FAILURES`` (20), ``NAVSTUDY_LOGIN_LOCK_S`` (30),
``NAVSTUDY_LOGIN_LOCK_MAX_S`` (900), ``NAVSTUDY_HASH_THREADS`` (half the cores, at least 1),
``NAVSTUDY_HASH_MAX_WAITING`` (16), ``NAVSTUDY_PAIRING_ADDRESS_FAILURES`` (10),
``NAVSTUDY_PAIRING_GLOBAL_FAILURES`` (100).
"""

from __future__ import annotations

import asyncio
import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar, TypeVarTuple

from fastapi import HTTPException, status

from service.settings import env_int

T = TypeVar("T")
Args = TypeVarTuple("Args")
Clock = Callable[[], float]


ACCOUNT_FAILURES = env_int("NAVSTUDY_LOGIN_ACCOUNT_FAILURES", 5)
ADDRESS_FAILURES = env_int("NAVSTUDY_LOGIN_ADDRESS_FAILURES", 20)
LOCK_S = env_int("NAVSTUDY_LOGIN_LOCK_S", 30)
LOCK_MAX_S = env_int("NAVSTUDY_LOGIN_LOCK_MAX_S", 900)
# Half the cores hash (each hash is one lane, one core); the rest stay with the event loop.
HASH_THREADS = env_int("NAVSTUDY_HASH_THREADS", max(1, (os.cpu_count() or 2) // 2))
HASH_MAX_WAITING = env_int("NAVSTUDY_HASH_MAX_WAITING", 16)
PAIRING_ADDRESS_FAILURES = env_int("NAVSTUDY_PAIRING_ADDRESS_FAILURES", 10)
PAIRING_GLOBAL_FAILURES = env_int("NAVSTUDY_PAIRING_GLOBAL_FAILURES", 100)
FORGET_AFTER_S = 3600.0
MAX_KEYS = 10_000


class TooManyAttempts(HTTPException):
    """429 with ``Retry-After``: wait, or (for a pairing code) ask for a new one."""

    def __init__(self, detail: str, retry_after_s: float) -> None:
        super().__init__(
            status.HTTP_429_TOO_MANY_REQUESTS,
            detail,
            headers={"Retry-After": str(max(1, math.ceil(retry_after_s)))},
        )


@dataclass
class _Entry:
    failures: int = 0
    locked_until: float = 0.0
    last_failure: float = 0.0


@dataclass
class Backoff:
    """Failures per key, with an exponential lock-out from ``threshold`` failures on."""

    threshold: int
    base_s: float = LOCK_S
    max_s: float = LOCK_MAX_S
    clock: Clock = time.monotonic
    _entries: OrderedDict[str, _Entry] = field(default_factory=OrderedDict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def retry_after(self, key: str) -> float:
        """Seconds until ``key`` may try again (0: it may now)."""
        with self._lock:
            entry = self._entries.get(key)
            return 0.0 if entry is None else max(0.0, entry.locked_until - self.clock())

    def fail(self, key: str) -> float:
        """Count a failure; the lock-out it starts, in seconds (0: none yet)."""
        now = self.clock()
        with self._lock:
            entry = self._entries.pop(key, None) or _Entry()
            if now - entry.last_failure > FORGET_AFTER_S:
                entry = _Entry()
            entry.failures += 1
            entry.last_failure = now
            lock = 0.0
            if entry.failures >= self.threshold:
                lock = min(self.max_s, self.base_s * 2 ** (entry.failures - self.threshold))
                entry.locked_until = now + lock
            self._entries[key] = entry
            while len(self._entries) > MAX_KEYS:
                self._entries.popitem(last=False)
            return lock

    def reset(self, key: str) -> None:
        with self._lock:
            self._entries.pop(key, None)

    def failures(self, key: str) -> int:
        with self._lock:
            entry = self._entries.get(key)
            return 0 if entry is None else entry.failures


class HashPool:
    """argon2 in its own few threads, with a bound on how many may wait."""

    def __init__(self, threads: int = HASH_THREADS, max_waiting: int = HASH_MAX_WAITING) -> None:
        self._executor = ThreadPoolExecutor(threads, thread_name_prefix="navstudy-argon2")
        self._capacity = threads + max_waiting
        self._threads = threads
        self._pending = 0
        self._lock = threading.Lock()
        self.saturated = threading.Event()  # set while every hashing thread is busy

    def _submit(self, fn: Callable[[*Args], T], *args: *Args) -> Future[T]:
        with self._lock:
            if self._pending >= self._capacity:
                raise TooManyAttempts(
                    "too many logins at once: try again in a few seconds", retry_after_s=2
                )
            self._pending += 1
            if self._pending >= self._threads:
                self.saturated.set()
        future = self._executor.submit(fn, *args)
        future.add_done_callback(self._done)
        return future

    def _done(self, _: Future[Any]) -> None:
        with self._lock:
            self._pending -= 1
            if self._pending < self._threads:
                self.saturated.clear()

    async def run(self, fn: Callable[[*Args], T], *args: *Args) -> T:
        """From async code: waits without holding any thread of the shared pool."""
        return await asyncio.wrap_future(self._submit(fn, *args))

    def run_sync(self, fn: Callable[[*Args], T], *args: *Args) -> T:
        """From a worker thread (a sync route): bounded, but the caller's thread waits."""
        return self._submit(fn, *args).result()

    @property
    def pending(self) -> int:
        return self._pending


@dataclass
class Limits:
    """The limits of one service process, one per database engine (``auth.limits_for``)."""

    clock: Clock = time.monotonic
    account_failures: int = ACCOUNT_FAILURES
    address_failures: int = ADDRESS_FAILURES
    pairing_address_failures: int = PAIRING_ADDRESS_FAILURES
    pairing_global_failures: int = PAIRING_GLOBAL_FAILURES
    accounts: Backoff = field(init=False)
    addresses: Backoff = field(init=False)
    pairing_addresses: Backoff = field(init=False)
    pairing_failures: Backoff = field(init=False)
    hashing: HashPool = field(default_factory=HashPool)

    def __post_init__(self) -> None:
        self.accounts = Backoff(self.account_failures, clock=self.clock)
        self.addresses = Backoff(self.address_failures, clock=self.clock)
        self.pairing_addresses = Backoff(self.pairing_address_failures, clock=self.clock)
        self.pairing_failures = Backoff(self.pairing_global_failures, clock=self.clock)

    def check_login(self, address: str | None, username: str) -> None:
        """Raise 429 if the address or the account is locked out."""
        wait = max(
            self.addresses.retry_after(address or "?"),
            self.accounts.retry_after(username.lower()),
        )
        if wait > 0:
            raise TooManyAttempts(
                "too many failed logins for this account or from this address: "
                f"try again in {math.ceil(wait)} s",
                retry_after_s=wait,
            )

    def login_failed(self, address: str | None, username: str) -> float:
        """Count a failed login; the lock-out it starts, in seconds (0: none)."""
        return max(self.addresses.fail(address or "?"), self.accounts.fail(username.lower()))

    def login_succeeded(self, username: str) -> None:
        self.accounts.reset(username.lower())
