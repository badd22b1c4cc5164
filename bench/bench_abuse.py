"""The service under load and abuse, on loopback: does the e-stop still answer, does every
response get stored?

The service runs as its own process (``python -m service.cli serve``, no robot link: an e-stop
with no runtime answers ``confirmed: false`` at once, which measures the API's own path - its
authentication, its database lane, its answer - and not a robot's). This process is the busy lab
and the attacker, with an HTTP client. For SQLite and for PostgreSQL, in turn:

1. 200 concurrent tablet submissions (200 participants, each with a paired tablet and a completed
   trial, all posting their questionnaire at once), three such waves back to back: every one
   must be acknowledged (201), none 5xx, none lost (all in the database afterwards);
   requests/s and p99;
2. a login flood: 40 concurrent clients posting bad Basic credentials to ``/api/auth/token``;
3. a 100 MB body to ``/api/tablet/pair``, once with a Content-Length and once chunked;
4. 50 server-sent event streams held open (the service is started with room for 50 per user);

and during each, the e-stop API (``POST /api/robots/jackal1/estop``, every 50 ms) and
``/api/health`` (every 100 ms), asked from a process of their own (the operator is not the
attacker: the attacker's busy client must not be timed as the service's delay): their median,
p99 and failures. Target: e-stop p99 under 100 ms,
the health check answering throughout. Last, what ``synchronous=FULL`` costs SQLite: 200
single-row commits on this disk with FULL and with NORMAL.

Every phase is bounded in count and time; the whole run takes about three minutes.

Usage: ``python bench/bench_abuse.py [--backend sqlite|postgres|both] [--submissions 200]
[--rounds 3] [--phases submissions,logins,bodies,streams]``.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import sqlite3
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import sqlalchemy as sa

from service.security import token_digest
from testkit.api_client import create_accounts, token_of
from testkit.postgres import fresh_schema
from testkit.processes import Processes, free_port, wait_for_http
from testkit.study_http import BENCH_PROTOCOL

PROTOCOL = {**BENCH_PROTOCOL, "slug": "abuse", "title": "abuse"}
EXP = {"Authorization": f"Bearer {token_of('exp')}"}
# Idle connections expire before the service closes them (keep-alive 5 s), as a browser would
# retry: a request sent on a connection that the service is closing that very moment fails.
LIMITS = httpx.Limits(max_connections=400, max_keepalive_connections=400, keepalive_expiry=2.0)


def figures(values: list[float]) -> str:
    if not values:
        return "no answers"
    data = np.array(values) * 1000
    return (
        f"median {np.median(data):7.1f} ms  p99 {np.percentile(data, 99):7.1f} ms  "
        f"max {data.max():7.1f} ms  (n={len(data)})"
    )


def _probe_process(base: str, headers: dict[str, str], stop: Any, out: Any) -> None:
    """The operator's side, in a process of its own: its own client and event loop, so that
    what the attacker's client spends (40 connections on one loop) is not counted as the
    service's delay."""

    async def probe() -> tuple[list[float], list[float], list[str]]:
        estop: list[float] = []
        health: list[float] = []
        failures: list[str] = []

        async def every(period: float, ask: Any, into: list[float], what: str) -> None:
            while not stop.is_set():
                started = time.perf_counter()
                try:
                    reply = await ask()
                    if reply.status_code != 200:
                        failures.append(f"{what}: {reply.status_code}")
                    else:
                        into.append(time.perf_counter() - started)
                except httpx.HTTPError as exc:
                    failures.append(f"{what}: {type(exc).__name__}")
                await asyncio.sleep(max(0.0, period - (time.perf_counter() - started)))

        async with httpx.AsyncClient(base_url=base, timeout=10) as http:
            await http.get("/api/health")
            out.send("ready")
            estop_path = "/api/robots/jackal1/estop"
            await asyncio.gather(
                every(
                    0.05,
                    lambda: http.post(estop_path, json={"engage": True}, headers=headers),
                    estop,
                    "e-stop",
                ),
                every(0.1, lambda: http.get("/api/health"), health, "health"),
            )
        return estop, health, failures

    out.send(asyncio.run(probe()))


class Probe:
    """The e-stop and the health check, asked at a steady rate (from another process) while a
    phase runs."""

    def __init__(self, base: str) -> None:
        self.base = base
        self.estop: list[float] = []
        self.health: list[float] = []
        self.failures: list[str] = []

    def __enter__(self) -> Probe:
        context = multiprocessing.get_context("spawn")
        self._stop = context.Event()
        self._results, sender = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_probe_process, args=(self.base, EXP, self._stop, sender), daemon=True
        )
        self._process.start()
        if not self._results.poll(60) or self._results.recv() != "ready":
            raise RuntimeError("the probe process did not start")
        return self

    async def stop(self) -> None:
        self._stop.set()
        self.estop, self.health, self.failures = await asyncio.to_thread(self._results.recv)
        await asyncio.to_thread(self._process.join, 10)

    def report(self, phase: str) -> None:
        print(f"  {phase}")
        print(f"    e-stop API   {figures(self.estop)}")
        print(f"    /api/health  {figures(self.health)}")
        if self.failures:
            kinds = {f: self.failures.count(f) for f in set(self.failures)}
            print(f"    failures: {kinds}")

    def __exit__(self, *_: Any) -> None:
        pass


async def prepare(http: httpx.AsyncClient, database_url: str, count: int) -> list[tuple]:
    """``count`` participants with a session, a completed trial and a tablet token each."""
    study = (await http.post("/api/studies", json={"protocol": PROTOCOL}, headers=EXP)).json()
    gate = asyncio.Semaphore(1)  # one robot: one trial armed or running at a time

    async def one(i: int) -> tuple[int, int]:
        participant = (
            await http.post(
                f"/api/studies/{study['id']}/participants",
                json={"consent_given": True, "consent_form_version": "1"},
                headers=EXP,
            )
        ).json()
        async with gate:
            session = (
                await http.post(f"/api/participants/{participant['id']}/sessions", headers=EXP)
            ).json()
            schedule = await http.get(
                f"/api/participants/{participant['id']}/schedule", headers=EXP
            )
            trial = schedule.json()[0]["id"]
            for action in ("arm", "start", "complete"):
                reply = await http.post(f"/api/trials/{trial}/{action}", headers=EXP)
                assert reply.status_code == 200, reply.text
            return session["id"], trial

    made = await asyncio.gather(*(one(i) for i in range(count)))
    engine = sa.create_engine(database_url.replace("postgresql://", "postgresql+psycopg://"))
    tablets = []
    with engine.begin() as connection:
        for session_id, trial in made:
            token = f"bench-tablet-{uuid.uuid4().hex}"
            connection.execute(
                sa.text("UPDATE study_session SET tablet_token_hash = :h WHERE id = :i"),
                {"h": token_digest(token), "i": session_id},
            )
            tablets.append((trial, token))
    engine.dispose()
    return tablets


async def instrument_items(
    http: httpx.AsyncClient, trial: int, token: str
) -> tuple[dict[str, int], str]:
    shown = (await http.get("/api/tablet/forms/next", headers={"X-Tablet-Token": token})).json()
    return {item["id"]: 3 for item in shown["instrument"]["items"]}, shown["instrument"]["id"]


async def submissions(
    http: httpx.AsyncClient, tablets: list[tuple], database_url: str, rounds: int
) -> None:
    """``rounds`` waves of ``len(tablets) // rounds`` concurrent submissions, back to back,
    under one probe: one wave lasts about three seconds, too few e-stops for a p99."""
    answers, instrument = await instrument_items(http, *tablets[0])
    times: list[float] = []
    codes: list[int | str] = []
    rates: list[float] = []

    async def submit(trial: int, token: str) -> None:
        sheet = {
            "idempotency_key": f"k-{trial}-bench",
            "instrument": instrument,
            "answers": answers,
        }
        started = time.perf_counter()
        try:
            reply = await http.post(
                f"/api/trials/{trial}/responses",
                json=sheet,
                headers={"X-Tablet-Token": token},
                timeout=60,
            )
            codes.append(reply.status_code)
            times.append(time.perf_counter() - started)
        except httpx.HTTPError as exc:
            codes.append(type(exc).__name__)

    wave = len(tablets) // rounds
    probe = Probe(str(http.base_url)).__enter__()
    for start in range(0, wave * rounds, wave):
        started = time.perf_counter()
        await asyncio.gather(*(submit(trial, token) for trial, token in tablets[start:][:wave]))
        rates.append(wave / (time.perf_counter() - started))
    await probe.stop()
    engine = sa.create_engine(database_url.replace("postgresql://", "postgresql+psycopg://"))
    with engine.connect() as connection:
        stored = connection.execute(sa.text("SELECT count(*) FROM questionnaire_response")).scalar()
    engine.dispose()
    counted = {str(c): codes.count(c) for c in set(codes)}
    errors = sum(1 for c in codes if not isinstance(c, int) or c >= 500)
    print(
        f"  {rounds} x {wave} concurrent tablet submissions: answers {counted}, 5xx or lost "
        f"connection {errors}, stored {stored} of {wave * rounds}"
    )
    print(f"    {np.median(rates):7.1f} requests/s (median of the waves)   each: {figures(times)}")
    probe.report("during the submissions")


async def login_flood(http: httpx.AsyncClient, seconds: float = 8.0) -> None:
    codes: list[int | str] = []
    deadline = time.monotonic() + seconds
    bad = httpx.BasicAuth("exp", "not-the-password")

    async def attacker() -> None:
        while time.monotonic() < deadline:
            try:
                reply = await http.post("/api/auth/token", auth=bad, json={}, timeout=30)
                codes.append(reply.status_code)
            except httpx.HTTPError as exc:
                codes.append(type(exc).__name__)

    probe = Probe(str(http.base_url)).__enter__()
    await asyncio.gather(*(attacker() for _ in range(40)))
    await probe.stop()
    counted = {str(c): codes.count(c) for c in set(codes)}
    print(f"  login flood, 40 clients for {seconds:g} s: {len(codes)} attempts answered {counted}")
    probe.report("during the login flood")


async def big_body(http: httpx.AsyncClient, base: str) -> None:
    size = 100 * 1024 * 1024
    probe = Probe(str(http.base_url)).__enter__()
    results = []
    for chunked in (False, True):

        async def body() -> Any:
            chunk = b"0" * (1024 * 1024)
            for _ in range(size // len(chunk)):
                yield chunk

        headers = {"Content-Type": "application/json"}
        content: Any = body()
        if not chunked:
            headers["Content-Length"] = str(size)
        started = time.perf_counter()
        try:
            async with httpx.AsyncClient(base_url=base, timeout=60) as attacker:
                reply = await attacker.post("/api/tablet/pair", content=content, headers=headers)
                outcome = f"{reply.status_code} {reply.text[:80]!r}"
        except httpx.HTTPError as exc:  # the server closed the connection mid-body
            outcome = f"{type(exc).__name__} (connection closed by the service)"
        results.append((chunked, time.perf_counter() - started, outcome))
    await asyncio.sleep(1)  # the probes go on a little after the attack
    await probe.stop()
    for chunked, took, outcome in results:
        kind = "chunked" if chunked else "with Content-Length"
        print(f"  100 MB body {kind}: {outcome} after {took * 1000:.0f} ms")
    probe.report("during the 100 MB bodies")


async def event_streams(http: httpx.AsyncClient, study: int, count: int = 50) -> None:
    path = f"/web/studies/{study}/robot-events"
    contexts, readers, codes = [], [], []
    probe = Probe(str(http.base_url)).__enter__()
    started = time.perf_counter()
    try:
        for _ in range(count):
            context = http.stream("GET", path, headers=EXP, timeout=10)
            reply = await context.__aenter__()
            contexts.append(context)
            codes.append(reply.status_code)
            if reply.status_code == 200:
                lines = reply.aiter_lines()
                readers.append(lines)
                await lines.__anext__()
        opened = time.perf_counter() - started
        await asyncio.sleep(5)  # hold them while the probes run
        api = await http.get(f"/api/studies/{study}", headers=EXP, timeout=10)
        print(
            f"  {count} event streams: {codes.count(200)} open in {opened * 1000:.0f} ms, "
            f"refused {len(codes) - codes.count(200)}; the API meanwhile: {api.status_code}"
        )
        over = await http.get(path, headers=EXP, timeout=10)
        print(f"    one more stream than the cap: {over.status_code}")
    finally:
        await probe.stop()
        for context in contexts:
            await context.__aexit__(None, None, None)
    probe.report(f"with {count} event streams open")


PHASES = ("submissions", "logins", "bodies", "streams")


async def run_backend(
    name: str,
    database_url: str,
    folder: Path,
    count: int,
    rounds: int = 3,
    phases: tuple[str, ...] = PHASES,
) -> None:
    print(f"\n== {name} ==")
    create_accounts(database_url)
    processes = Processes(folder)
    port = free_port()
    env = {
        "NAVSTUDY_DATABASE_URL": database_url,
        "NAVSTUDY_DATA_DIR": str(folder / f"data-{name}"),
        "NAVSTUDY_EVENT_STREAMS_PER_USER": "50",  # one user holds the 50 streams of phase 4
        "NAVSTUDY_EVENT_STREAMS_TOTAL": "50",
    }
    for key in ("NAVSTUDY_ZENOH_CONFIG", "NAVSTUDY_ZENOH_CONNECT"):
        os.environ.pop(key, None)
    processes.start(f"service-{name}", ["service.cli", "serve", "--port", str(port)], env=env)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/api/health", processes, timeout=60)
        async with httpx.AsyncClient(base_url=base, limits=LIMITS, timeout=30) as http:
            started = time.perf_counter()
            tablets = await prepare(http, database_url, count * rounds)
            took = time.perf_counter() - started
            print(f"  prepared {count * rounds} participants in {took:.1f} s")
            probe = Probe(str(http.base_url)).__enter__()
            await asyncio.sleep(3)
            await probe.stop()
            probe.report("idle (the baseline)")
            if "submissions" in phases:
                await submissions(http, tablets, database_url, rounds)
            if "logins" in phases:
                await login_flood(http)
            if "bodies" in phases:
                await big_body(http, base)
            if "streams" in phases:
                studies = (await http.get("/api/studies", headers=EXP)).json()
                await event_streams(http, studies[0]["id"])
        processes.check_running()
    finally:
        processes.close()


def sqlite_commit_cost(folder: Path, commits: int = 200) -> None:
    print("\n== SQLite: what synchronous=FULL costs a commit on this disk (WAL) ==")
    for mode in ("NORMAL", "FULL"):
        path = folder / f"sync-{mode}.db"
        connection = sqlite3.connect(path, isolation_level=None)
        connection.execute("PRAGMA journal_mode=WAL")
        connection.execute(f"PRAGMA synchronous={mode}")
        connection.execute("CREATE TABLE t (x TEXT)")
        times = []
        for i in range(commits):
            started = time.perf_counter()
            connection.execute("BEGIN")
            connection.execute("INSERT INTO t VALUES (?)", (f"row {i}" * 20,))
            connection.execute("COMMIT")
            times.append(time.perf_counter() - started)
        connection.close()
        print(f"  synchronous={mode:6}  one-row commit: {figures(times)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("sqlite", "postgres", "both"), default="both")
    parser.add_argument("--submissions", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=3, help="waves of submissions")
    parser.add_argument(
        "--phases",
        default=",".join(PHASES),
        help=f"which phases to run, comma-separated (default: all of {', '.join(PHASES)})",
    )
    args = parser.parse_args()
    phases = tuple(args.phases.split(","))
    if unknown := set(phases) - set(PHASES):
        parser.error(f"--phases: unknown {', '.join(sorted(unknown))}; choose from {PHASES}")
    print(
        "bench_abuse: loopback only; no robot runs, so every e-stop answers confirmed: false "
        "(the API's own path is what is measured)"
    )
    with tempfile.TemporaryDirectory(prefix="bench-abuse-") as tmp:
        folder = Path(tmp)
        if args.backend in ("sqlite", "both"):
            url = f"sqlite:///{folder / 'abuse.db'}"
            asyncio.run(run_backend("SQLite", url, folder, args.submissions, args.rounds, phases))
        if args.backend in ("postgres", "both"):
            with fresh_schema("bench") as url:
                backend = run_backend(
                    "PostgreSQL", url, folder, args.submissions, args.rounds, phases
                )
                asyncio.run(backend)
        sqlite_commit_cost(folder)


if __name__ == "__main__":
    main()
