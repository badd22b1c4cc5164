"""Password hashing and API tokens.

Passwords are hashed with argon2id; API tokens are random and stored only as their SHA-256, so
a leaked database holds nothing that logs in.
"""

from __future__ import annotations

import hashlib
import secrets

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

_hasher = PasswordHasher()
TOKEN_PREFIX = "nst_"


def hash_password(password: str) -> str:
    if len(password) < 8:
        raise ValueError("password: must be at least 8 characters long")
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
