"""Telling a URL from a local path, and keeping secrets out of every name the tools print or write.

A URL is `<protocol>://...` (s3://bucket/key, gs://bucket/key, https://host/path, or an fsspec chain such as
`simplecache::s3://bucket/key`); anything else, and `file://` URLs, is a local path. Nothing here imports fsspec.

A URL that carries a secret (a password in `user:password@host`, or a signed-URL / token query parameter) is
refused: the input's name is written into resolved_config.json, the manifest, rejects.jsonl and every error
message, so a secret in it would end up in all of them. Credentials come from each library's own chain instead
(environment variables, config files, instance metadata).
"""

from __future__ import annotations

import re
from urllib.parse import parse_qsl, urlsplit

from ..errors import OccflowError

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*)://")
_LOCAL_PROTOCOLS = frozenset({"file", "local"})
# Query parameter names (lower case) whose value is a credential: signed URLs of S3, GCS and Azure, OAuth tokens,
# API keys. Any name holding one of these words counts.
_SECRET_WORDS = ("signature", "sig", "token", "credential", "secret", "password", "passwd", "key", "auth")
# A URL inside free text (an exception's message): up to whitespace or a quote.
_URL_IN_TEXT = re.compile(r"(?:[A-Za-z][A-Za-z0-9+.\-]*::)*[A-Za-z][A-Za-z0-9+.\-]*://[^\s'\"<>]+")
_NETLOC = re.compile(r"([^/?#]*)(.*)", re.DOTALL)
REDACTED = "***"


class SecretInURLError(OccflowError):
    """A URL given as input or output carries a secret (a password or a signed-URL / token parameter)."""


def _last_url(text: str) -> str:
    """The last member of an fsspec chain ("simplecache::s3://b/k" -> "s3://b/k")."""
    return text.rsplit("::", 1)[-1]


def protocol(text: str) -> str | None:
    """The protocol of a URL ("s3" for s3://b/k, of the last member of a chain), or None for a local path."""
    m = _SCHEME.match(_last_url(str(text)))
    return m.group(1).lower() if m else None


def is_url(text: object) -> bool:
    """Whether `text` names a remote object (a URL of any protocol but file://), not a local path."""
    if not isinstance(text, str):
        return False
    proto = protocol(text)
    return proto is not None and proto not in _LOCAL_PROTOCOLS


def local_path(text: str) -> str:
    """A local path as given, or the path of a file:// URL."""
    text = str(text)
    if protocol(text) in _LOCAL_PROTOCOLS and "::" not in text:
        return text.split("://", 1)[1]
    return text


def _secret_param(name: str) -> bool:
    name = name.lower()
    return any(word in name for word in _SECRET_WORDS)


def secrets_in(url: str) -> list[str]:
    """What in `url` is a secret, as words for a message ("a password", "query parameter X-Amz-Signature")."""
    found = []
    for member in str(url).split("::"):
        if not _SCHEME.match(member):
            continue
        parts = urlsplit(member)
        userinfo, at, _host = parts.netloc.rpartition("@")
        if at and ":" in userinfo:
            found.append("a password (user:password@)")
        found += [f"query parameter {name}" for name, _ in parse_qsl(parts.query, keep_blank_values=True)
                  if _secret_param(name)]
    return found


def _redact_one(url: str) -> str:
    out = []
    for member in url.split("::"):
        m = _SCHEME.match(member)
        if not m:
            out.append(member)
            continue
        netloc, tail = _NETLOC.match(member[m.end():]).groups()
        _userinfo, at, host = netloc.rpartition("@")
        if at:
            netloc = f"{REDACTED}@{host}"
        path, q, query = tail.partition("?")
        if q:
            query = "&".join(f"{p.split('=', 1)[0]}={REDACTED}" if _secret_param(p.split("=", 1)[0]) else p
                             for p in query.split("&"))
        out.append(f"{m.group(0)}{netloc}{path}{q}{query}")
    return "::".join(out)


def redact(text: object) -> str:
    """`text` with every URL's user:password@ and secret query values replaced by ***; safe to print or write."""
    return _URL_IN_TEXT.sub(lambda m: _redact_one(m.group(0)), str(text))


def check_url(url: str) -> str:
    """`url` itself if it carries no secret; else SecretInURLError naming what (with the URL redacted)."""
    found = secrets_in(url)
    if found:
        raise SecretInURLError(
            f"refused: this URL carries a secret ({', '.join(found)}), which would be written into the dataset's "
            "files and printed in messages; give credentials the storage library's standard way instead "
            "(for s3:// the AWS_* environment variables, ~/.aws or an instance role; for gs:// "
            "GOOGLE_APPLICATION_CREDENTIALS or `gcloud auth application-default login`)",
            path=redact(url),
        )
    return url


def basename(url: str) -> str:
    """The last path segment of a URL or path, without a query ("s3://b/dir/f.tfrecord?x=1" -> "f.tfrecord")."""
    text = _last_url(str(url))
    m = _SCHEME.match(text)
    if m:
        text = text[m.end():].split("?", 1)[0].split("#", 1)[0]
        text = text.partition("/")[2] if "/" in text else text
    return text.rstrip("/").rsplit("/", 1)[-1]
