"""occflow's bundled protos use private package names, so occflow shares a process with packages that register
TensorFlow's or Waymo's own protos (here the PyPI `tfrecord` reader, which registers tensorflow.Example)."""

import subprocess
import sys

import pytest

pytest.importorskip("tfrecord")

_OCCFLOW = "import occflow_data.readers; from occflow_data.readers.womd import read_scenarios"
_TFRECORD = "import tfrecord; from tfrecord import example_pb2 as tf_example"
_CHECK = (
    "assert tf_example.Example.DESCRIPTOR.full_name == 'tensorflow.Example';"
    "from occflow_data.readers.protos import example_pb2, scenario_pb2;"
    "assert not example_pb2.Example.DESCRIPTOR.full_name.startswith('tensorflow.');"
    "assert not scenario_pb2.Scenario.DESCRIPTOR.full_name.startswith('waymo.');"
    "print(len(read_scenarios(r'{path}')))"
)


@pytest.mark.parametrize("first", ["tfrecord", "occflow"])
def test_occflow_and_tfrecord_in_one_process(first, example_file):
    """Both import orders, each in a fresh interpreter (the descriptor pool is per process); then occflow still
    reads a real tf.Example record."""
    order = [_TFRECORD, _OCCFLOW] if first == "tfrecord" else [_OCCFLOW, _TFRECORD]
    code = ";".join([*order, _CHECK.format(path=example_file)])
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1"
