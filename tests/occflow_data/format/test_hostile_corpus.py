"""The corpus of mutated blobs that broke the decoders of issue 27 (tests/fixtures/hostile_blobs, gzipped; index.json
records each one's source blob, mutation and what the old decoder did: a TypeError, KeyError, IndexError,
RuntimeError or RecursionError from deep inside, 47 s and 2 GB for one, 2 s and 0.8 GB for another). Every one
now goes through every door as the fuzz tests require: decoded, or refused by a check as a BlobError, within the
memory and CPU budget."""

from __future__ import annotations

import gzip
import json
import tracemalloc
from pathlib import Path

import pytest

from occflow_testing import fuzz

CORPUS = Path(__file__).resolve().parents[2] / "fixtures" / "hostile_blobs"
INDEX = json.loads((CORPUS / "index.json").read_text())


def test_the_corpus_covers_every_kind_of_old_failure():
    old = " ".join(e["old"] for e in INDEX)
    for kind in ("TypeError", "KeyError", "IndexError", "RuntimeError", "RecursionError", "over 20 s"):
        assert kind in old, kind
    assert len(INDEX) >= 20


@pytest.mark.parametrize("entry", INDEX, ids=[e["file"] for e in INDEX])
def test_a_corpus_blob_is_decoded_or_refused_within_budget(entry):
    data = gzip.decompress((CORPUS / entry["file"]).read_bytes())
    tracemalloc.start()
    try:
        got = [fuzz.run_one(door, decode, entry["member"], data, entry["mutation"])
               for door, decode in fuzz.doors().items()]
    finally:
        tracemalloc.stop()
    bad = [o for o in got if o.bad]
    assert not bad, [(o.door, o.result, o.error, o.peak >> 20, o.cpu) for o in bad]
