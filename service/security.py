"""Password hashing, the password policy and API tokens.

Passwords are hashed with argon2id; API tokens are random and stored only as their SHA-256, so
a leaked database holds nothing that logs in. A password must be at least
``MIN_PASSWORD_LENGTH`` characters, not be one of the common passwords shipped in
``service/data/common-passwords.txt`` and not be the username.
"""

from __future__ import annotations

import hashlib
import secrets
from functools import cache
from pathlib import Path

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

# argon2id as OWASP's password storage cheat sheet has it: 19 MiB, two passes, one lane. One
# lane keeps a hash on one core; the library's default (64 MiB, three passes, four lanes) runs
# four threads a hash, so two logins at once took every core of a small lab server from the event
# loop that answers the e-stop. Hashes made with other parameters are redone at their next login.
_hasher = PasswordHasher(time_cost=2, memory_cost=19 * 1024, parallelism=1)
TOKEN_PREFIX = "nst_"
MIN_PASSWORD_LENGTH = 10
MAX_PASSWORD_LENGTH = 1024
COMMON_PASSWORDS = Path(__file__).resolve().parent / "data" / "common-passwords.txt"


@cache
def _common_passwords() -> frozenset[str]:
    lines = COMMON_PASSWORDS.read_text(encoding="utf-8").splitlines()
    return frozenset(line.strip().lower() for line in lines if line and not line.startswith("#"))


def password_problem(password: str, username: str | None = None) -> str | None:
    """Why ``password`` is refused, or None when it may be used."""
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"must be at least {MIN_PASSWORD_LENGTH} characters long"
    if len(password) > MAX_PASSWORD_LENGTH:
        return f"must be at most {MAX_PASSWORD_LENGTH} characters long"
    if "\x00" in password:
        return "must not contain a NUL character"
    folded = password.lower()
    if folded in _common_passwords():
        return "is one of the most common passwords: choose another"
    if username and folded == username.lower():
        return "must not be the username"
    return None


def hash_password(password: str, username: str | None = None) -> str:
    problem = password_problem(password, username)
    if problem:
        raise ValueError(f"password: {problem}")
    return _hasher.hash(password)


@cache
def dummy_hash() -> str:
    """A hash to verify against for an unknown or disabled user, so that it takes as long as a
    wrong password for a real one (a login's timing does not tell which usernames exist)."""
    return _hasher.hash(secrets.token_urlsafe(16))


def verify_or_dummy(password_hash: str | None, password: str) -> bool:
    """Verify ``password``; against :func:`dummy_hash` (always False) when there is no hash."""
    if password_hash is None:
        verify_password(dummy_hash(), password)
        return False
    return verify_password(password_hash, password)


def needs_rehash(password_hash: str) -> bool:
    """Whether a stored hash was made with other parameters than new ones are."""
    try:
        return _hasher.check_needs_rehash(password_hash)
    except InvalidHashError:
        return False


def rehash(password: str) -> str:
    """A new hash of a password that was just verified (the policy is not applied again: the
    password is the user's already, and refusing it here would lock them out)."""
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def token_digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()
