"""The ``navstudy`` command.

Service commands run here; the robot-side commands (``runtime``, ``sim``, ...) run
``python -m policy_runtime`` in place of this process (``exec``), so that the service package never
imports torch and Ctrl-C reaches the runtime directly.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import getpass
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

import uvicorn

from policy_runtime.protocol.commands import ROBOT_COMMANDS
from policy_runtime.protocol.ros_keys import add_wire_arguments
from service.settings import Settings

if TYPE_CHECKING:  # imported where used: each command loads only what it needs
    import socket

    from fastapi import FastAPI
    from sqlalchemy import Engine
    from sqlmodel import Session

Change = Callable[["Session", argparse.Namespace], str]
"""A ``navstudy user`` change: done in the session, it returns the line that reports it."""

RENAMED = {
    "export": "renamed: 'navstudy policy export SOURCE TARGET' copies a checkpoint, "
    "'navstudy study export STUDY --out FILE' writes a study's data"
}
"""Old command names, refused with where their work went."""
KEEP_ALIVE_S = 5
"""How long an idle keep-alive connection is kept open (uvicorn closes it after)."""
MAX_HEADER_BYTES = 16 * 1024
"""The most a request line and headers may take (h11: 400 beyond); real browsers send ~2 KiB."""
GRACEFUL_SHUTDOWN_S = 5
"""How long a stop waits for open requests (event streams end at once: :class:`service.
http_server.StoppingServer`); a second Ctrl-C does not wait."""


FORCED_EXIT = 130
"""The exit status of a stop forced by a second signal (128 + SIGINT, as a shell reports it)."""


def settings_of(args: argparse.Namespace) -> Settings:
    """The settings, with the ``--data-dir`` and ``--database-url`` a command was given."""
    overrides: dict[str, Any] = {}
    if getattr(args, "data_dir", None):
        overrides["data_dir"] = args.data_dir
    if getattr(args, "database_url", None):
        overrides["database_url"] = args.database_url
    return Settings(**overrides)


class StoppingServer(uvicorn.Server):
    """uvicorn's server, stopping the way one Ctrl-C should stop a service beside a robot.

    uvicorn waits for every open connection before it runs the app's shutdown, and an event
    stream (an open runner page) never ends by itself: each stop used to wait out the graceful
    time-out and then print the cancelled streams' tracebacks. Here the stop first closes the
    app's :class:`service.limits.Notifier`, which ends every stream at once. A second SIGINT or
    SIGTERM while stopping ends the process at once (exit 130): uvicorn's own "force quit"
    skips the app's shutdown, which leaves the zenoh session open, and the process would then
    never exit. What was committed stays committed; a request cut off was never answered, so
    its client retries (the tablet's answers carry idempotency keys)."""

    def __init__(self, config: uvicorn.Config, app: FastAPI) -> None:
        super().__init__(config)
        self.app = app

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if self.should_exit:
            print("navstudy serve: a second signal: stopped at once", file=sys.stderr, flush=True)
            os._exit(FORCED_EXIT)
        super().handle_exit(sig, frame)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        notifier = getattr(self.app.state, "notifier", None)  # set by the app's lifespan
        if notifier is not None:
            notifier.close()
        await super().shutdown(sockets)


def serve_config(app: FastAPI, args: argparse.Namespace, settings: Settings) -> uvicorn.Config:
    """uvicorn's config for the service: h11 (its header bound applies) with a deadline for each
    request's head. No limit_concurrency: uvicorn would answer 503 to an e-stop too once the
    limit is reached (the service bounds its own work instead)."""
    from service.http_server import HeadDeadlineProtocol

    return uvicorn.Config(
        app,
        host=args.host,
        port=args.port,
        log_level=args.log_level,
        http=HeadDeadlineProtocol.with_timeout(settings.header_timeout_s),
        proxy_headers=True,
        forwarded_allow_ips=settings.forwarded_allow_ips,
        timeout_keep_alive=KEEP_ALIVE_S,
        h11_max_incomplete_event_size=MAX_HEADER_BYTES,
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
    )


def cmd_serve(args: argparse.Namespace) -> int:
    from service import server_log
    from service.app import create_app

    settings = settings_of(args)
    app = create_app(settings)
    server = StoppingServer(serve_config(app, args, settings), app)
    server_log.install()  # after uvicorn's config, which set up logging
    # What is loaded by now (FastAPI, SQLAlchemy, pydantic, zenoh) lives as long as the
    # process; freezing it keeps a full collection of it off the requests that come later, an
    # e-stop among them.
    gc.collect()
    gc.freeze()
    with contextlib.suppress(KeyboardInterrupt):  # uvicorn raises the SIGINT it caught again
        server.run()
    return 0 if server.started else 1


def cmd_db_upgrade(args: argparse.Namespace) -> int:
    from service.db.engine import make_engine, upgrade

    settings = settings_of(args)
    settings.ensure_dirs()
    engine = make_engine(settings.resolved_database_url)
    try:
        upgrade(engine, args.revision)
    finally:
        engine.dispose()
    print(f"database at {engine.url.render_as_string(hide_password=True)} is at {args.revision}")
    return 0


def _user_db(args: argparse.Namespace) -> Engine:
    from service.db.engine import make_engine, upgrade

    settings = settings_of(args)
    settings.ensure_dirs()
    engine = make_engine(settings.resolved_database_url)
    upgrade(engine)
    return engine


def _password(args: argparse.Namespace, prompt: str) -> str:
    password = os.environ.get(args.password_env) if args.password_env else None
    if password is None:
        password = getpass.getpass(prompt)
    return password


def _user_command(args: argparse.Namespace, change: Change) -> int:
    """Run ``change(db, args)`` in one transaction; a refused field exits 2 with the reason."""
    from sqlmodel import Session

    from service.errors import DomainError

    engine = _user_db(args)
    try:
        with Session(engine) as db:
            message = change(db, args)
            db.commit()
    except DomainError as exc:
        print(f"navstudy user {args.user}: {exc}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    print(message)
    return 0


def cmd_user_add(args: argparse.Namespace) -> int:
    from service.users import create_user

    password = _password(args, f"password for {args.username}: ")

    def change(db: Session, args: argparse.Namespace) -> str:
        create_user(db, args.username, password, args.role, actor="cli")
        return f"user {args.username} ({args.role}) created"

    return _user_command(args, change)


def cmd_user_passwd(args: argparse.Namespace) -> int:
    from service.users import get_user, set_password

    password = _password(args, f"new password for {args.username}: ")

    def change(db: Session, args: argparse.Namespace) -> str:
        set_password(db, get_user(db, args.username), password, actor="cli")
        return f"password of {args.username} changed; their browser sessions ended"

    return _user_command(args, change)


def cmd_user_disable(args: argparse.Namespace) -> int:
    from service.users import get_user, set_disabled

    disabled = args.user == "disable"

    def change(db: Session, args: argparse.Namespace) -> str:
        set_disabled(db, get_user(db, args.username), disabled, actor="cli")
        if disabled:
            return f"user {args.username} disabled; their sessions ended, their tokens revoked"
        return f"user {args.username} enabled"

    return _user_command(args, change)


def cmd_user_role(args: argparse.Namespace) -> int:
    from service.users import get_user, set_role

    def change(db: Session, args: argparse.Namespace) -> str:
        set_role(db, get_user(db, args.username), args.role, actor="cli")
        return f"user {args.username} is now {args.role}"

    return _user_command(args, change)


def cmd_user_end_sessions(args: argparse.Namespace) -> int:
    from service.users import end_sessions, get_user

    def change(db: Session, args: argparse.Namespace) -> str:
        ended = end_sessions(db, get_user(db, args.username), actor="cli")
        return f"{ended} browser session(s) of {args.username} ended"

    return _user_command(args, change)


def cmd_user_list(args: argparse.Namespace) -> int:
    from sqlmodel import Session

    from service.users import list_users

    engine = _user_db(args)
    try:
        with Session(engine) as db:
            rows = list_users(db)
    finally:
        engine.dispose()
    print(f"{'username':<24} {'role':<13} state")
    for user in rows:
        print(f"{user.username:<24} {user.role:<13} {'disabled' if user.disabled else 'enabled'}")
    return 0


def cmd_zenoh_credentials(args: argparse.Namespace) -> int:
    from policy_runtime.protocol.zenoh_access import parse_robot, write_lab_configs

    try:
        robots = {robot.robot_id: robot for robot in map(parse_robot, args.robot)}
        for text in args.runtime_config:
            robot_id, _, path = text.partition("=")
            if robot_id not in robots or not path:
                raise ValueError(f"runtime-config: {text!r} must be ID=FILE for a --robot ID")
            robots[robot_id] = robots[robot_id].with_runtime_config(Path(path).read_text())
    except (ValueError, OSError) as exc:
        print(f"navstudy zenoh credentials: --{exc}", file=sys.stderr)
        return 2
    written = write_lab_configs(
        args.out,
        list(robots.values()),
        router_listen=args.listen or ["tcp/0.0.0.0:7447"],
        router_endpoint=args.router,
        dictionary_path=args.dictionary_path or str((args.out / "users.txt").resolve()),
    )
    for path in written:
        print(f"wrote {path}")
    print(f"passwords: {args.out / 'users.txt'} (0600; existing ones kept)")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from service.demo import run_demo

    return run_demo(
        args.port, args.data_dir, host=args.host, ros=args.ros, ros_domain=args.ros_domain
    )


def _add_db_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data-dir",
        help="the service's data folder, its SQLite database in it (overrides "
        "NAVSTUDY_DATA_DIR; the demo's is data/demo)",
    )
    parser.add_argument("--database-url", help="overrides NAVSTUDY_DATABASE_URL")


Commands = argparse._SubParsersAction  # argparse's own name for add_subparsers()' result


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="navstudy", description="Run and analyze human studies of social robot navigation."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_serve(sub)
    _add_demo(sub)
    _add_db(sub)
    _add_user(sub)
    _add_zenoh(sub)
    _add_study(sub)
    _add_analyze(sub)
    for name in ROBOT_COMMANDS:
        sub.add_parser(name, help=f"robot side: see 'navstudy {name} --help'", add_help=False)
    return parser


def _add_serve(sub: Commands[argparse.ArgumentParser]) -> None:
    serve = sub.add_parser("serve", help="run the web service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument(
        "--log-level",
        choices=("debug", "info", "warning"),
        default="info",
        help="debug adds the access-log lines of the routes pages and tablets poll",
    )
    _add_db_options(serve)
    serve.set_defaults(_run=cmd_serve)


def _add_demo(sub: Commands[argparse.ArgumentParser]) -> None:
    demo = sub.add_parser(
        "demo", help="service, runtime and simulator on this machine (SQLite), for a first look"
    )
    demo.add_argument("--port", type=int, default=8000)
    demo.add_argument("--host", default="127.0.0.1")
    demo.add_argument("--data-dir", type=Path, default=Path("data/demo"))
    add_wire_arguments(demo)  # the simulated robot's wire, as the runtime and the sim take it
    demo.set_defaults(_run=cmd_demo)


def _add_db(sub: Commands[argparse.ArgumentParser]) -> None:
    db = sub.add_parser("db", help="database maintenance").add_subparsers(dest="db", required=True)
    upgrade = db.add_parser("upgrade", help="apply migrations")
    upgrade.add_argument("revision", nargs="?", default="head")
    _add_db_options(upgrade)
    upgrade.set_defaults(_run=cmd_db_upgrade)


def _add_user(sub: Commands[argparse.ArgumentParser]) -> None:
    from service.db.models import Role

    roles = [role.value for role in Role]
    user = sub.add_parser("user", help="accounts").add_subparsers(dest="user", required=True)

    def command(
        name: str, help_text: str, run: Callable[[argparse.Namespace], int]
    ) -> argparse.ArgumentParser:
        """A ``navstudy user`` command on the account USERNAME (``list``: on none)."""
        parser = user.add_parser(name, help=help_text)
        if name != "list":
            parser.add_argument("username")
        parser.set_defaults(_run=run)
        return parser

    add = command("add", "create an account", cmd_user_add)
    add.add_argument("--role", choices=roles, required=True)
    add.add_argument("--password-env", help="read the password from this environment variable")
    passwd = command(
        "passwd",
        "set a user's password (resets a forgotten one; their sessions end)",
        cmd_user_passwd,
    )
    passwd.add_argument("--password-env", help="read the password from this environment variable")
    command(
        "disable",
        "disable an account (its sessions end, its API tokens are revoked)",
        cmd_user_disable,
    )
    command("enable", "enable a disabled account again", cmd_user_disable)
    command("role", "give an account another role", cmd_user_role).add_argument(
        "role", choices=roles
    )
    command("end-sessions", "end every browser session of an account", cmd_user_end_sessions)
    command("list", "list the accounts, their roles and states", cmd_user_list)
    for parser in user.choices.values():  # last: they follow each command's own arguments
        _add_db_options(parser)


def _add_zenoh(sub: Commands[argparse.ArgumentParser]) -> None:
    zenoh = sub.add_parser("zenoh", help="zenoh logins and access control").add_subparsers(
        dest="zenoh", required=True
    )
    credentials = zenoh.add_parser(
        "credentials",
        help="make (or extend) a lab's zenoh logins: router config with the access list, one "
        "client config per identity",
        description="Writes, into --out: users.txt (every identity's password, 0600; existing "
        "passwords are kept, so run it again to add a robot), router.json5 (logins and the "
        "default-deny access list) and <identity>.json5 for service, observer and, per robot, "
        "runtime-<id>, robot-<id> (its zenoh-bridge-ros2dds) and sim-<id>.",
    )
    credentials.add_argument("--out", type=Path, required=True, help="folder to write into")
    credentials.add_argument(
        "--robot",
        action="append",
        required=True,
        metavar="ID[=NAMESPACE]",
        help="a robot, with its bridge namespace if it has one (repeat for several)",
    )
    credentials.add_argument(
        "--runtime-config",
        action="append",
        default=[],
        metavar="ID=FILE",
        help="the runtime config of robot ID: its bridge namespace and topic names are granted "
        "instead of the defaults (a real Jackal's camera and odometry)",
    )
    credentials.add_argument(
        "--router",
        default="tcp/zenoh-router:7447",
        metavar="EP",
        help="the endpoint clients connect to (default: the compose router)",
    )
    credentials.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="EP",
        help="the router's listen endpoints (default tcp/0.0.0.0:7447)",
    )
    credentials.add_argument(
        "--dictionary-path",
        metavar="PATH",
        help="where the router will read users.txt (default: its path here; compose: "
        "/etc/navstudy/zenoh/users.txt)",
    )
    credentials.set_defaults(_run=cmd_zenoh_credentials)


def _add_study(sub: Commands[argparse.ArgumentParser]) -> None:
    from service import study_export_cli

    study = sub.add_parser("study", help="a study's data").add_subparsers(
        dest="study", required=True
    )
    export = study.add_parser(
        "export",
        help="write a study's tidy export (CSV or parquet), from a service or the database",
        description="Writes a study's tidy export (one row per item response, the format "
        "'navstudy analyze' reads) into FILE: from a running service with an API token (--url, "
        "--token or $NAVSTUDY_TOKEN), or from the database directly (--data-dir, "
        "--database-url). Withdrawn participants are left out unless --include-withdrawn.",
    )
    study_export_cli.configure(export)
    export.set_defaults(_run=study_export_cli.run)


def _add_analyze(sub: Commands[argparse.ArgumentParser]) -> None:
    from analysis import cli as analysis_cli

    analyze = sub.add_parser("analyze", help="summaries, statistics and plots from a tidy export")
    analysis_cli.configure(analyze)
    analyze.set_defaults(_run=analysis_cli.run)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``navstudy`` console script (and ``python -m service.cli``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ROBOT_COMMANDS:
        os.execv(sys.executable, [sys.executable, "-m", "policy_runtime", *argv])
    if argv and argv[0] in RENAMED:
        print(f"navstudy {argv[0]}: {RENAMED[argv[0]]}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args._run
    return int(run(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
