"""The hand-written kernels of posecore.geometry against the library versions, at the sizes their callers use.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_geometry.py [--repeats 200]``. Prints the median wall time per
call of each kernel and of its library reference (scipy, or pinocchio in a Python loop where scipy has no
batched SE(3) exp), same run:
- the association gate's rotation log on (m, n) = (40, 40) relative rotations (``so3_log_batch`` vs ``so3_log``);
- the batched predict's SE(3) exp of 40 twists (``se3_exp_batch`` vs scipy's ``RigidTransform.from_exp_coords``);
- matrix -> quaternion of 351 rotations (one object path: ``matrix_to_quat_wxyz`` vs scipy).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from posecore import geometry as g


def median_us(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    R = Rotation.from_rotvec(rng.normal(size=(1600, 3)) * 0.2).as_matrix().reshape(40, 40, 3, 3)
    xi = rng.normal(size=(40, 6)) * 1e-3  # twist * dt at 1 kHz
    xi_scipy = xi  # RigidTransform's exp coordinates are [rotvec; translation part], the project's order
    Rq = Rotation.random(351, random_state=1).as_matrix()
    rows = [
        ("gate log, 40 x 40", lambda: g.so3_log_batch(R), lambda: g.so3_log(R)),
        ("predict exp, 40 twists", lambda: g.se3_exp_batch(xi),
         lambda: RigidTransform.from_exp_coords(xi_scipy).as_matrix()),
        ("matrix -> quaternion, 351", lambda: g.matrix_to_quat_wxyz(Rq),
         lambda: Rotation.from_matrix(Rq).as_quat(scalar_first=True)),
    ]
    assert np.allclose(g.se3_exp_batch(xi), RigidTransform.from_exp_coords(xi_scipy).as_matrix(), atol=1e-12)
    print(f"{'what':28s} {'kernel (us)':>12s} {'library (us)':>13s} {'ratio':>6s}")
    for name, kernel, library in rows:
        k, lib = median_us(kernel, args.repeats), median_us(library, args.repeats)
        print(f"{name:28s} {k:12.1f} {lib:13.1f} {lib / k:6.2f}")


if __name__ == "__main__":
    main()
