"""The credentials of a deployment's users: one small TOML file each (``user``, ``password``),
readable by its owner only, generated once per deployment (``secrets.token_urlsafe``, 192 bits)
and kept afterwards."""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from fanfive.capture.errors import InputError
from fanfive.capture.toml_file import read_toml

from .subjects import inbox_prefix


@dataclass(frozen=True)
class Credentials:
    """One user of a deployment; its replies come on its own :attr:`inbox`."""

    user: str
    password: str

    @property
    def inbox(self) -> str:
        return inbox_prefix(self.user)


def read_credentials(path: str | Path) -> Credentials:
    """A credentials file back; errors name the file and field."""
    doc = read_toml(path, "credentials file")
    user, password = doc.get("user"), doc.get("password")
    if not isinstance(user, str) or not user or not isinstance(password, str) or not password:
        raise InputError(f"{path}: a credentials file needs 'user' and 'password' strings")
    return Credentials(user, password)


def write_private(path: Path, text: str) -> None:
    """Write ``path`` readable by its owner only (created so, never widened)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.chmod(path, 0o600)


def credentials_for(folder: Path, user: str) -> Credentials:
    """``user``'s credentials in ``folder`` (``USER.toml``): read if there, else generated."""
    path = folder / f"{user}.toml"
    if path.is_file():
        return read_credentials(path)
    c = Credentials(user, secrets.token_urlsafe(24))
    write_private(
        path,
        f"# fanfive broker credentials of {user!r}: keep private\n"
        f'user = "{c.user}"\npassword = "{c.password}"\n',
    )
    return c
