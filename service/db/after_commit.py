"""Things noted on a database session, handed to an engine's followers once the session commits.

The trial flow tells the robot link what it armed, and the event streams learn that a study's
trials changed, only after the change is durable: a rolled-back transaction announces nothing.
Followers run on the committing thread, so they must be quick and must not block; one that fails
is logged and does not fail a commit that already happened.
"""

from __future__ import annotations

import logging
import threading
import weakref
from collections.abc import Callable
from typing import Generic, TypeVar

from sqlalchemy import Engine, event
from sqlalchemy.orm import SessionTransaction
from sqlmodel import Session

log = logging.getLogger(__name__)

T = TypeVar("T")


class CommitChannel(Generic[T]):
    """One kind of announcement: :meth:`note` it on a session, :meth:`follow` it on an engine."""

    def __init__(self, name: str) -> None:
        self._key = f"navstudy.{name}"
        self._followers: weakref.WeakKeyDictionary[Engine, list[Callable[[T], None]]] = (
            weakref.WeakKeyDictionary()
        )
        self._lock = threading.Lock()
        event.listen(Session, "after_commit", self._deliver)
        event.listen(Session, "after_transaction_end", self._discard)

    def note(self, db: Session, item: T) -> None:
        db.info.setdefault(self._key, []).append(item)

    def follow(self, engine: Engine, follower: Callable[[T], None]) -> Callable[[], None]:
        """Call ``follower`` with every item committed on ``engine``; returns the function that
        stops it."""
        with self._lock:
            self._followers.setdefault(engine, []).append(follower)

        def unfollow() -> None:
            with self._lock:
                followers = self._followers.get(engine, [])
                if follower in followers:
                    followers.remove(follower)

        return unfollow

    def _deliver(self, db: Session) -> None:
        items = db.info.pop(self._key, None)
        if not items:
            return
        try:
            engine = db.get_bind()
        except Exception:  # a session bound to no single engine: nobody can follow it
            return
        if not isinstance(engine, Engine):  # bound to a connection: followers follow engines
            return
        with self._lock:
            followers = list(self._followers.get(engine, []))
        for item in items:
            for follower in followers:
                try:
                    follower(item)
                except Exception:  # the commit happened; a follower's bug must not undo it
                    log.exception("%s follower failed on %r", self._key, item)

    def _discard(self, db: Session, transaction: SessionTransaction) -> None:
        if transaction.parent is None:  # the outermost transaction ended without a commit
            db.info.pop(self._key, None)
