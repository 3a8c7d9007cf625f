"""Command-line arguments that may be local paths or URLs of an object store (s3://, gs://, any fsspec URL).

`PathOrURL` checks a local path as click.Path does and passes a URL on (refusing one that carries a secret);
`fetched` gives the local copy of a URL argument for the commands that read every byte of it anyway (validate)
or that read small files (submissions), and names the URL, not the copy, in every message.
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click

from ..errors import OccflowError
from ..urls import ObjectStoreError, SecretInURLError, basename, check_url, is_url, redact

log = logging.getLogger(__name__)


class PathOrURL(click.ParamType):
    """A local path (checked like click.Path(exists=..., file_okay=..., dir_okay=...)) or a URL, kept a str."""

    name = "path"

    def __init__(self, exists: bool = True, file_okay: bool = True, dir_okay: bool = True):
        self._path = click.Path(exists=exists, file_okay=file_okay, dir_okay=dir_okay, path_type=Path)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path | str:
        if isinstance(value, str) and is_url(value):
            try:
                return check_url(value)
            except SecretInURLError as e:
                self.fail(str(e), param, ctx)
        return self._path.convert(value, param, ctx)


@contextlib.contextmanager
def fetched(arg: Path | str) -> Iterator[tuple[Path, dict[str, str]]]:
    """(a local path for `arg`, {local text: URL} to rewrite messages with): the argument itself when local; for a
    URL, its object or every object under its prefix copied to a private temp directory (removed at the end)."""
    if not is_url(str(arg)):
        yield Path(arg), {}
        return
    from ..urls import download

    url = str(arg).rstrip("/")
    with tempfile.TemporaryDirectory(prefix="occflow-fetch-") as d:
        local = Path(d) / (basename(url) or "data")
        try:
            size = download(url, local)
        except ObjectStoreError as e:
            raise click.ClickException(f"{redact(url)}: {e.strerror}") from None
        log.info("%s: %.1f MB copied to a temp directory to read", redact(url), size / 1e6)
        names = {str(local): url}
        try:
            yield local, names
        except OccflowError as e:
            raise click.ClickException(shown(str(e), names)) from None


def shown(text: str, names: dict[str, str]) -> str:
    """`text` with each local copy's path replaced by the URL it stands for."""
    for local, url in names.items():
        text = text.replace(local, url)
    return text
