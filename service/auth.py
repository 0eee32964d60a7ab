"""Bearer tokens: kept as SHA-256 digests, compared in constant time.

Each configured entry is `owner:token`, a bare `token` (its owner is then a digest
prefix) or `owner:sha256:HEX` so that a tokens file need not hold the token itself.
With no tokens at all, every request belongs to the owner "anonymous" and the
service only listens on loopback (enforced by `isph serve`).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from pathlib import Path

ANONYMOUS = "anonymous"


def digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class TokenTable:
    entries: tuple[tuple[str, str], ...]  # (owner, sha256 hex digest)

    @property
    def open(self) -> bool:
        """True when no tokens are configured: requests need no token."""
        return not self.entries

    def owner_of(self, token: str | None) -> str | None:
        """The owner of a presented token, or None. Every entry is compared, so the
        time taken does not depend on which entry (if any) matches."""
        if self.open:
            return ANONYMOUS
        if not token:
            return None
        presented = digest(token)
        found = None
        for owner, expected in self.entries:
            if hmac.compare_digest(presented, expected):
                found = owner
        return found


def parse_entries(text: str, source: str) -> list[tuple[str, str]]:
    entries = []
    for number, raw in enumerate(text.replace(",", "\n").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        owner, sep, rest = line.partition(":")
        if not sep:
            owner, rest = "", line
        if rest.startswith("sha256:"):
            hexdigest = rest.removeprefix("sha256:").strip().lower()
            if len(hexdigest) != 64 or any(c not in "0123456789abcdef" for c in hexdigest):
                raise ValueError(f"{source} entry {number}: sha256 digest must be 64 hex digits")
        else:
            if len(rest) < 16:
                raise ValueError(f"{source} entry {number}: a token must be at least 16 characters")
            hexdigest = digest(rest)
        entries.append((owner.strip() or f"token-{hexdigest[:8]}", hexdigest))
    return entries


def load_tokens(tokens: str | None, tokens_file: Path | None) -> TokenTable:
    entries = parse_entries(tokens, "ISPH_TOKENS") if tokens else []
    if tokens_file is not None:
        try:
            text = Path(tokens_file).read_text()
        except OSError as exc:
            raise ValueError(f"tokens_file: cannot read {tokens_file} ({exc.strerror})") from None
        entries += parse_entries(text, f"tokens_file {tokens_file}")
    return TokenTable(tuple(entries))


def new_token(owner: str) -> tuple[str, str]:
    """A fresh token and the line to put in a tokens file for it."""
    token = secrets.token_urlsafe(32)
    return token, f"{owner}:sha256:{digest(token)}"
