"""Steps per second of fpr.Plant, the Gymnasium environments (single and vectorised,
N = 1, 8, 64) beside fpr-sim's closed-loop tick (fpr.simulate). A timing script, not a test.

    python crates/fpr-py/bench/bench_gym.py [--quick]

Figures printed: per-tick cost of a whole closed-loop flight of fpr-sim (plant, sensing,
controller, actuators, metrics; Rust only), of a bare plant step from Python, and env
steps per second (one env step = frame_skip plant ticks; reported for frame_skip 1 and
10) for FprEnv and FprVectorEnv (env steps summed over the N envs).
"""

import argparse
import os
import time

import numpy as np

import fpr
import fpr.gym as fg


def best(f, repeat=3):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    ap.add_argument("--scenarios", nargs="*", default=list(fg.ENVIRONMENTS.values()))
    args = ap.parse_args()
    k = 0.2 if args.quick else 1.0
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for sc in args.scenarios:
        print(f"== {sc}")
        d = 2.0 * k
        run = fpr.simulate(None, sc, duration=d)
        ticks = round(d / run.dt)
        print(f"fpr-sim closed-loop tick (fpr.simulate, {d:.1f} s): {1e6 * run.wall_time / ticks:8.1f} us/tick"
              f"  = {ticks / run.wall_time:9.0f} ticks/s")
        p = fpr.Plant.from_scenario(sc)
        w = p.rotor_speeds
        n = int(2000 * k)
        dt = best(lambda: [p.step(w) for _ in range(n)])
        print(f"Plant.step from Python (one call per tick):   {1e6 * dt / n:8.1f} us/step  = {n / dt:9.0f} steps/s")
        p.reset()
        dt = best(lambda: p.step(w, steps=n))
        print(f"Plant.step(steps=n) (Rust loop):              {1e6 * dt / n:8.1f} us/tick  = {n / dt:9.0f} ticks/s")
        for fs in (1, 10):
            env = fg.FprEnv(sc, frame_skip=fs, init_noise=0.0)
            env.reset(seed=0)
            a = np.zeros(env.action_space.shape, np.float32)
            m = int((2000 if fs == 1 else 300) * k)

            def go():
                env.reset(seed=0)
                for _ in range(m):
                    env.step(a)

            dt = best(go, 2)
            print(f"FprEnv frame_skip={fs:2d}:                        {m / dt:9.0f} env steps/s ({m * fs / dt:9.0f} ticks/s)")
        for fs in (1, 10):
            for nenv in (1, 8, 64):
                for threads in (1, 2):
                    ve = fg.FprVectorEnv(sc, nenv, frame_skip=fs, init_noise=0.0, threads=threads)
                    ve.reset(seed=0)
                    acts = np.zeros(ve.action_space.shape, np.float32)
                    m = max(5, int((400 if fs == 1 else 60) * k * 8 / max(nenv, 8)))

                    def go():
                        for _ in range(m):
                            ve.step(acts)

                    dt = best(go, 2)
                    print(f"FprVectorEnv N={nenv:2d} frame_skip={fs:2d} threads={threads}: "
                          f"{nenv * m / dt:9.0f} env steps/s ({nenv * m * fs / dt:9.0f} ticks/s)")


    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
