"""The fsspec filesystem behind a URL (fsspec is imported only here, and only when a URL is used).

Options come from fsspec's own configuration (FSSPEC_<PROTOCOL>_<OPTION> environment variables or its config
files, e.g. FSSPEC_S3_ENDPOINT_URL) and each library's credential chain (botocore: AWS_* variables, ~/.aws, the
instance role; gcsfs: GOOGLE_APPLICATION_CREDENTIALS, gcloud's application-default login, the GCE metadata
server). occflow passes no credential, records none, and keeps these libraries' DEBUG logs (which print request
headers) out of a DEBUG root logger.

One choice differs from a library default: gcsfs, when the credentials GOOGLE_APPLICATION_CREDENTIALS names cannot
be used, falls back silently to anonymous access (and then fails with 401/403 far from the cause); here a broken
credentials file is an error naming that variable.
"""

from __future__ import annotations

import errno
import logging
import os
from typing import Any

from .faults import NO_CREDENTIALS, ObjectAccessError, ObjectStoreError, classify, describe
from .names import check_url, protocol, redact

_EXTRAS = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs"}
# Their DEBUG output prints requests with their headers (a session token among them): it is let through only when
# asked for by name (logging.getLogger("botocore").setLevel(DEBUG), S3FS_LOGGING_LEVEL), never by a DEBUG root.
_STORAGE_LOGGERS = ("botocore", "aiobotocore", "boto3", "s3transfer", "s3fs", "gcsfs", "fsspec", "urllib3",
                    "google", "google_auth_httplib2", "aiohttp", "requests_oauthlib", "oauthlib")


def _cap_library_logging() -> None:
    """Storage libraries whose loggers would inherit DEBUG from the root get INFO (see _STORAGE_LOGGERS)."""
    for name in _STORAGE_LOGGERS:
        logger = logging.getLogger(name)
        if logger.level == logging.NOTSET and logger.getEffectiveLevel() < logging.INFO:
            logger.setLevel(logging.INFO)


def _options(proto: str) -> dict[str, Any]:
    """Storage options occflow adds to fsspec's configuration for `proto` (none but the gcs credential check)."""
    if proto in ("gs", "gcs") and os.environ.get("GOOGLE_APPLICATION_CREDENTIALS"):
        import fsspec.config

        if "token" not in fsspec.config.conf.get("gcs", {}) and "token" not in fsspec.config.conf.get("gs", {}):
            return {"token": "google_default"}
    return {}


def filesystem(url: str) -> tuple[Any, str]:
    """(fsspec filesystem, path within it) for `url` (fsspec keeps one instance per protocol and options).

    Raises:
        SecretInURLError: the URL carries a secret.
        ObjectStoreError: fsspec or the protocol's library is not installed, or the protocol is unknown.
        ObjectAccessError: the credentials the environment names cannot be used.
    """
    check_url(url)
    proto = protocol(url) or "file"
    _cap_library_logging()
    try:
        import fsspec
        from fsspec.core import url_to_fs
    except ImportError:
        raise ObjectStoreError(errno.ENOSYS, "URLs need fsspec: pip install 'occflow[cloud]'", url) from None
    try:
        return url_to_fs(url, **_options(proto))
    except ImportError as e:
        extra = _EXTRAS.get(proto)
        hint = f"pip install 'occflow[cloud]' (it brings {extra})" if extra else f"install its fsspec backend ({e})"
        raise ObjectStoreError(errno.ENOSYS, f"{proto}:// URLs need {extra or 'a library'}: {hint}", url) from None
    except ValueError as e:
        if "protocol" not in str(e).lower():
            raise
        known = ", ".join(p for p in ("s3", "gs", "az", "abfs", "http", "https", "hf") if p in
                          fsspec.available_protocols())
        raise ObjectStoreError(errno.EINVAL, f"unknown URL protocol {proto!r} (known: {known}, ...)", url) from None
    except Exception as e:
        if classify(e) != NO_CREDENTIALS:
            raise
        where = "; check the file GOOGLE_APPLICATION_CREDENTIALS names" if proto in ("gs", "gcs") else ""
        raise ObjectAccessError(errno.EACCES, f"the credentials for {proto}:// cannot be used ({describe(e)}){where}",
                                url) from e


def forget_filesystems() -> None:
    """Drop the filesystems made so far (and fsspec's cached instances), so the next call reads the environment
    anew: for tests that change endpoints or credentials between runs in one process."""
    try:
        from fsspec.spec import AbstractFileSystem
    except ImportError:
        return
    for cls in _all_subclasses(AbstractFileSystem):
        clear = getattr(cls, "clear_instance_cache", None)
        if clear is not None:
            clear()


def _all_subclasses(cls: type) -> set[type]:
    out = set()
    for sub in cls.__subclasses__():
        out.add(sub)
        out |= _all_subclasses(sub)
    return out


def display(url: str) -> str:
    """`url` as printed in messages (secrets redacted)."""
    return redact(url)
