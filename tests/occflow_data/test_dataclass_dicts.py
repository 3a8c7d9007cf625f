"""occflow_data.dataclass_dicts: dataclasses from dicts, unknown keys refused."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from occflow_data.dataclass_dicts import check_known_keys, dataclass_from_dict


@dataclass(frozen=True)
class _Opts:
    a: int
    b: str = "x"


class _Bad(ValueError):
    pass


def test_builds_and_refuses_unknown_or_missing_keys():
    assert dataclass_from_dict(_Opts, {"a": 1}, "opts") == _Opts(1, "x")
    with pytest.raises(_Bad, match=r"unknown opts keys \['c', 'd'\]; valid keys are \['a', 'b'\]"):
        dataclass_from_dict(_Opts, {"a": 1, "d": 2, "c": 3}, "opts", _Bad)
    with pytest.raises(_Bad, match="bad opts: .*'a'"):
        dataclass_from_dict(_Opts, {"b": "y"}, "opts", _Bad)
    check_known_keys(_Opts, {"b": "y"}, "opts")  # known keys only: no error
