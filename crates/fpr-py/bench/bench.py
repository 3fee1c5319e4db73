"""Python-side cost of one `Robot.dynamics` call and one `Controller.step` (timeit,
median of many repeats), with the inputs of the Rust criterion benchmarks
(`cargo bench -p fpr-core --bench model` / `--bench control`) for the overhead ratio.

Usage: python crates/fpr-py/bench/bench.py [--repeat 200] [--number 2000]

Measured on the 2-core development machine while other builds ran (load 3-6), medians:
Robot.dynamics 4.5-7.1 us (Rust decoupled_model 1.6-1.9 us); Controller.step 7.0-10.1 us
(Rust cascade_tick_pid 3.8-5.3 us, 2.7 us on a quiet machine); Controller.step_batch
2.9-5.1 us per tick (the tick itself: the Python overhead is amortised away).
"""

import argparse
import statistics
import timeit
from pathlib import Path

import numpy as np

import fpr

ROBOTS = Path(__file__).resolve().parents[3] / "robots"


def median_us(stmt, repeat, number):
    times = timeit.repeat(stmt, repeat=repeat, number=number)
    per = [t / number * 1e6 for t in times]
    return statistics.median(per), min(per)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--number", type=int, default=2000)
    a = ap.parse_args()
    robot = fpr.Robot.load(ROBOTS / "three_drones.toml")
    # benches/model.rs
    q = np.array([0.1, -0.2, 1.0, 0.05, -0.04, 0.3, -0.4, -0.5, -0.6])
    qd = np.array([0.2, 0.1, -0.1, 0.3, -0.2, 0.1, 0.4, -0.3, 0.2])
    eta = np.array([0.05, -0.02, 0.1, 0.03, 0.02, -0.1, -0.04, 0.01, 0.2])
    eta_d = np.array([0.1, 0.2, -0.1, 0.0, 0.3, 0.1, -0.2, 0.1, 0.0])
    dyn = median_us(lambda: robot.dynamics(q, qd, eta, eta_d), a.repeat, a.number)
    # benches/control.rs (cascade PID tick)
    ctrl = fpr.Controller(robot, workspace=None)  # CascadeParams::thesis: no workspace box
    est = {
        "q": np.array([0.01, -0.02, 1.0, 0.02, -0.01, 0.03, -0.45, -0.5, -0.55]),
        "qd": np.array([0.02, 0.01, -0.01, 0.03, -0.02, 0.01, 0.04, -0.03, 0.02]),
        "eta": np.array([0.05, -0.5, 0.1, 0.4, 0.22, -0.1, -0.4, 0.21, 0.2]),
        "eta_dot": np.array([0.1, 0.2, -0.1, 0.0, 0.3, 0.1, -0.2, 0.1, 0.0]),
    }
    sp = {"q": np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5])}
    step = median_us(lambda: ctrl.step(est, sp, 1e-3), a.repeat, a.number)
    # The same ticks batched (one call, GIL released), per tick.
    n = 1000
    est_b = {k: np.tile(v, (n, 1)) for k, v in est.items()}
    sp_b = {"q": np.tile(sp["q"], (n, 1))}
    batch = median_us(lambda: ctrl.step_batch(est_b, sp_b, 1e-3), max(a.repeat // 20, 5), 1)
    batch = (batch[0] / n, batch[1] / n)
    for label, (med, best) in [
        ("Robot.dynamics (three_drones)", dyn),
        ("Controller.step (three_drones cascade PID)", step),
        ("Controller.step_batch per tick (N = 1000)", batch),
    ]:
        print(f"{label:48s} median {med:7.2f} us   min {best:7.2f} us")


if __name__ == "__main__":
    main()
