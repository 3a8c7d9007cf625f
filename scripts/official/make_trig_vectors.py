"""TensorFlow's own float32 sin/cos on a set of angles: test vectors for occflow_data/raster/reference_trig.py.

Runs ONLY inside the throwaway venv of scripts/official/requirements.txt. TF evaluates sin/cos with Eigen's packet
kernel on full SIMD packets (`tf_packet_*`, measured on a 4096-element tensor) and with the C library's sinf/cosf on
a one-element tensor (`tf_scalar_*`, the path the SDC rotation angle takes in the reference renderer).

Usage (from the repo root):
    /work/venvs/waymo-gt/bin/python scripts/official/make_trig_vectors.py --out tests/fixtures/gt/tf_sincos.npz
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import numpy as np
import tensorflow as tf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    # Yaw-like angles (heading + pi/2 - sdc_yaw spans about [-2.5 pi, 2.5 pi]), small ones, and quadrant edges.
    special = np.concatenate([np.float32(np.pi / 4) * np.arange(-10, 11), [0.0, -0.0, 1e-5, -1e-5, 3e-4, -3e-4]])
    angles = np.concatenate([rng.uniform(-8.0, 8.0, 4096 - 256), rng.uniform(-0.8, 0.8, 256 - special.size), special])
    angles = angles.astype(np.float32)
    packet_sin = tf.sin(tf.constant(angles)).numpy()
    packet_cos = tf.cos(tf.constant(angles)).numpy()
    scalar = angles[:1024]
    scalar_sin = np.array([tf.sin(tf.constant(a.reshape(1, 1, 1, 1))).numpy().item() for a in scalar], np.float32)
    scalar_cos = np.array([tf.cos(tf.constant(a.reshape(1, 1, 1, 1))).numpy().item() for a in scalar], np.float32)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out,
        angles=angles,
        tf_packet_sin=packet_sin,
        tf_packet_cos=packet_cos,
        scalar_angles=scalar,
        tf_scalar_sin=scalar_sin,
        tf_scalar_cos=scalar_cos,
    )
    print(f"wrote {args.out}: {angles.size} packet and {scalar.size} scalar angles, tf {tf.__version__}")


if __name__ == "__main__":
    main()
