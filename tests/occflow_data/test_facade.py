"""The package façade: occflow_data.open_dataset / dataset_info are the dataset package's functions themselves (PEP 562
forwarding), so their signatures cannot drift, and `import occflow_data` stays light."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys

import pytest

import occflow_data
from occflow_data import dataset


def test_the_top_level_entry_points_are_the_real_functions():
    from occflow_data import dataset_info, open_dataset

    assert open_dataset is dataset.open_dataset and dataset_info is dataset.dataset_info
    assert occflow_data.open_dataset is dataset.open_dataset
    assert list(inspect.signature(occflow_data.open_dataset).parameters) == [
        "root", "columns", "channels", "zero_others", "reuse_outputs"]
    assert {"open_dataset", "dataset_info", "__version__"} <= set(dir(occflow_data))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        occflow_data.nope  # noqa: B018


def test_importing_the_package_loads_no_dataset_code():
    code = ("import json, sys, occflow_data; "
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('occflow_data.'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd="/")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == ["occflow_data._version"]
