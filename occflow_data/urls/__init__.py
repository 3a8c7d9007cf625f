"""Local paths and URLs (s3://, gs://, any fsspec protocol) behind one small set of file operations.

The bottom of occflow_data's I/O: readers stream input records through `open_read`, jobs expand and fingerprint
inputs with `expand` / `fingerprint`, and the writers of datasets in object stores build on `write_whole`,
`create_exclusive`, `delete` and `list_prefix`. fsspec (and s3fs / gcsfs, the `occflow[cloud]` extra) is imported
only when a URL is used. Faults and their retries: faults.py; secrets in URLs: names.py.
"""

from .faults import (
    ObjectAccessError,
    ObjectNotFoundError,
    ObjectStoreError,
    ObjectStoreUnavailableError,
    RetryPolicy,
    ShortReadError,
    with_retries,
)
from .filesystems import filesystem, forget_filesystems
from .names import SecretInURLError, basename, check_url, is_url, local_path, protocol, redact
from .objects import (
    ObjectInfo,
    create_exclusive,
    delete,
    download,
    exists,
    expand,
    fingerprint,
    has_magic,
    list_prefix,
    open_read,
    probe_create_exclusive,
    read_range,
    read_whole,
    replace_if_match,
    stat,
    supports_create_exclusive,
    write_whole,
)
from .reads import RangeReader

__all__ = [
    "ObjectAccessError", "ObjectInfo", "ObjectNotFoundError", "ObjectStoreError", "ObjectStoreUnavailableError",
    "RangeReader", "RetryPolicy", "SecretInURLError", "ShortReadError", "basename", "check_url", "create_exclusive",
    "delete", "download", "exists", "expand", "filesystem", "fingerprint", "forget_filesystems", "has_magic", "is_url",
    "list_prefix", "local_path", "open_read", "probe_create_exclusive", "protocol", "read_range", "read_whole",
    "redact", "replace_if_match", "stat", "supports_create_exclusive", "with_retries", "write_whole",
]
