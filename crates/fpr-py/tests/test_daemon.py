"""End to end: fpr-daemon and fpr-sitl as processes (lock-step, their own iceoryx2 root),
piloted from Python by fpr.daemon.Client — arming, take-off, tracking, landing, refused
requests, a streamed setpoint, its loss and the hold.

The binaries are looked up under target/{release,debug} (the newest pair; FPR_BIN_DIR
overrides; a warning when the sources are newer): `cargo build --profile test -p fpr-daemon
-p fpr-sim --bins` builds them (scripts/test-all.sh does; the unoptimised `dev` build is
about 8x slower and may exceed the time limit on a loaded machine). Every test is bounded (each wait has a timeout, the processes are killed at the
end, the root is removed) and takes well under 60 s.
"""

import json
import math
import os
import re
import signal
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import fpr
import fpr.messages as fm
from fpr.messages import Estimator, Failsafe, Mode

ROOT = Path(__file__).resolve().parents[3]
LIMIT = 60.0  # s of wall clock per test


def binary_dir():
    """The directory holding the newest fpr-daemon + fpr-sitl pair, or None."""
    if os.environ.get("FPR_BIN_DIR"):
        dirs = [Path(os.environ["FPR_BIN_DIR"])]
    else:
        target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
        dirs = [target / "release", target / "debug"]
    pairs = []
    for d in dirs:
        exes = [d / "fpr-daemon", d / "fpr-sitl"]
        if all(e.is_file() and os.access(e, os.X_OK) for e in exes):
            pairs.append((min(e.stat().st_mtime for e in exes), d))
    return max(pairs)[1] if pairs else None


def warn_if_stale(bin_dir):
    """A warning when the daemon's or the simulator's sources are newer than the binaries."""
    if bin_dir is None:
        return
    built = min((bin_dir / e).stat().st_mtime for e in ("fpr-daemon", "fpr-sitl"))
    sources = [f for c in ("fpr-core", "fpr-daemon", "fpr-sim") for f in (ROOT / "crates" / c / "src").rglob("*.rs")]
    newer = [f for f in sources if f.stat().st_mtime > built]
    if newer:
        warnings.warn(
            f"{bin_dir}/fpr-daemon, fpr-sitl are older than {newer[0].relative_to(ROOT)} (and {len(newer) - 1} more): "
            "rebuild with `cargo build --profile test -p fpr-daemon -p fpr-sim --bins`",
            stacklevel=1,
        )


BIN = binary_dir()
warn_if_stale(BIN)
if BIN is None and os.environ.get("CI") == "true":
    # CI builds the binaries (scripts/test-all.sh): a skip there would hide a broken build.
    raise RuntimeError("CI=true: fpr-daemon / fpr-sitl not found under target/{release,debug}")
# Only the tests that spawn the processes need the binaries; the others (client errors
# without a daemon, GIL and signals) always run.
needs_binaries = pytest.mark.skipif(
    BIN is None,
    reason="fpr-daemon / fpr-sitl not built under target/{release,debug}: "
    "run `cargo build -p fpr-daemon -p fpr-sim --bins` (scripts/test-all.sh does)",
)

SHORT = """name = "short"
description = "test: climb and hold"
coordinates = ["y1", "z1", "y2", "z2"]
continuity = 4
[[waypoint]]
t = 0
q = [-0.45, 0.45, 0.45, 0.45]
[[waypoint]]
t = 4
q = [-0.45, 0.75, 0.45, 0.75]
[[waypoint]]
t = 12
q = [-0.45, 0.75, 0.45, 0.75]
"""


class Processes:
    """fpr-daemon and fpr-sitl in lock-step on a fresh root; killed and cleaned up by stop()."""

    def __init__(self, tmp_path: Path, name: str, trajectory: bool, config: str | None):
        self.root = f"py{os.getpid()}_{name}"
        self.dir = tmp_path
        fpr.daemon.cleanup(self.root)
        args = [
            str(BIN / "fpr-daemon"),
            "--robot",
            str(ROOT / "robots/two_drones_prototype.toml"),
            "--root",
            self.root,
            "--lockstep",
        ]
        if trajectory:
            (tmp_path / "short.toml").write_text(SHORT)
            args += ["--trajectory", str(tmp_path / "short.toml")]
        if config:
            (tmp_path / "daemon.toml").write_text(config)
            args += ["--config", str(tmp_path / "daemon.toml")]
        self.daemon_err = open(tmp_path / "daemon.err", "w")
        self.sitl_err = open(tmp_path / "sitl.err", "w")
        self.daemon = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=self.daemon_err)
        self.sitl = subprocess.Popen(
            [
                str(BIN / "fpr-sitl"),
                "--scenario",
                "experiment_54s_low",
                "--root",
                self.root,
                "--lockstep",
                "--duration",
                "120",
                "--truth",
                str(tmp_path / "truth.jsonl"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=self.sitl_err,
        )

    def truth_at(self, t: float) -> np.ndarray:
        """The plant's true q_x (m) at simulated time t, from fpr-sitl --truth (forward
        kinematics of the plant's state every 10 ms): the judge of a flight, not the
        daemon's own estimate. Waits up to 5 s for the driver to write that instant."""
        end = time.monotonic() + 5.0
        while True:
            path = self.dir / "truth.jsonl"
            rows = [json.loads(ln) for ln in path.read_text().splitlines() if ln.endswith("}")] if path.exists() else []
            if rows and rows[-1]["t"] >= t:
                best = min(rows, key=lambda r: abs(r["t"] - t))
                assert abs(best["t"] - t) <= 0.006, (best["t"], t)
                return np.array(best["q_x"], dtype=float)
            assert time.monotonic() < end, f"no truth line at t = {t} s in {path}"
            time.sleep(0.05)

    def logs(self) -> str:
        self.daemon_err.flush()
        self.sitl_err.flush()
        return "\n".join(
            f"--- {n} ---\n{(self.dir / n).read_text()[-3000:]}" for n in ("daemon.err", "sitl.err")
        )

    def stop(self):
        for p in (self.sitl, self.daemon):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)
        self.daemon_err.close()
        self.sitl_err.close()
        fpr.daemon.cleanup(self.root)


@pytest.fixture
def spawn(tmp_path):
    started = []
    t0 = time.monotonic()

    def start(name, trajectory=True, config=None):
        p = Processes(tmp_path, name, trajectory, config)
        started.append(p)
        return p

    yield start
    for p in started:
        print(p.logs())  # shown by pytest when the test fails
        p.stop()
        assert not Path(fm.ROOT_DIR, p.root).exists()
        assert not [f for f in os.listdir("/dev/shm") if f.startswith(p.root + "_")]
    assert time.monotonic() - t0 < LIMIT + 15


class Deadline:
    def __init__(self, limit=LIMIT):
        self.end = time.monotonic() + limit

    def left(self):
        left = self.end - time.monotonic()
        assert left > 0, "test time limit reached"
        return left


def until(c, pred, what, dl, timeout=30.0):
    """The first status (newest of each read) satisfying pred, within timeout (and the test limit)."""
    end = time.monotonic() + min(timeout, dl.left())
    while True:
        s = c.status(timeout=max(0.0, end - time.monotonic()) + 0.5)
        if pred(s):
            return s
        assert time.monotonic() < end, f"timeout waiting for {what}; last status {fm.to_dict(s)}"


def modes(c):
    return [Mode(m) for m, _, _ in c.modes_seen]


def readme_block():
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    (code,) = [b for b in blocks if "fpr.daemon" in b]
    return code


@needs_binaries
def test_flight_piloted_from_python(spawn):
    dl = Deadline()
    p = spawn("flight")
    with fpr.daemon.Client(root=p.root) as c:
        assert not c.name.startswith(fm.DRIVER_NODE_PREFIX)
        assert c.name.startswith("fpr-client-py-")
        s = c.wait_for(Mode.DISARMED, timeout=dl.left(), estimator=Estimator.READY | Estimator.DRIVER_CONNECTED)
        assert s["failsafe"] == 0 and s["sensor_time_s"] > 0
        assert np.all(np.isfinite(s["q_x_m"]))
        # Refused on the ground, and counted: take-off while disarmed, an unknown request.
        r0 = int(s["rejected_requests"])
        c.take_off()
        c.publish("ModeRequest", fm.record("ModeRequest", request=99))
        s = until(c, lambda s: s["rejected_requests"] >= r0 + 2, "2 refused requests", dl, 10)
        assert s["rejected_requests"] == r0 + 2 and s["mode"] == Mode.DISARMED
        # The client refuses what is not a request at all, naming it.
        with pytest.raises(fpr.ParameterError) as e:
            c.request(99)
        assert e.value.field == "request" and e.value.value == "99"
        # The README's example flies the flight: armed, take-off, tracking, landing, disarmed.
        code = readme_block()
        assert 'root="demo"' in code
        ns: dict = {}
        exec(compile(code.replace('root="demo"', f'root="{p.root}"'), "README.md", "exec"), ns)
        seen = [Mode(m) for m, _, _ in ns["c"].modes_seen]
        assert seen == [Mode.DISARMED, Mode.ARMED, Mode.TAKE_OFF, Mode.TRACKING, Mode.LANDING, Mode.DISARMED], seen
        assert ns["c"].closed
        tracked = ns["s"]
        assert tracked["mode"] == Mode.TRACKING
        # Our own client again: the daemon is disarmed, no failsafe, one more flight.
        s = c.wait_for(Mode.DISARMED, timeout=5)
        assert s["failsafe"] == 0
        c.arm()
        c.wait_for(Mode.ARMED, timeout=10)
        c.take_off()
        c.wait_for(Mode.TAKE_OFF, timeout=10)
        s = c.wait_for(Mode.TRACKING, timeout=dl.left())
        # In flight: disarming is refused and counted, the flight goes on.
        r0 = int(s["rejected_requests"])
        c.disarm()
        s = until(c, lambda s: s["rejected_requests"] > r0, "refused disarm", dl, 10)
        assert s["mode"] == Mode.TRACKING and s["rejected_requests"] == r0 + 1
        s = until(c, lambda s: s["reference_time_s"] > 2.0, "2 s of tracking", dl)
        assert s["mode"] == Mode.TRACKING and s["failsafe"] == 0
        err = np.abs(s["q_x_m"] - s["reference_q_x_m"])
        assert np.all(err < 0.05), err
        # Judged by the plant: its joint points are where the reference is.
        truth = p.truth_at(float(s["sensor_time_s"]))
        assert np.all(np.abs(truth - s["reference_q_x_m"]) < 0.05), truth - s["reference_q_x_m"]
        c.land()
        c.wait_for(Mode.LANDING, timeout=10)
        s = c.wait_for(Mode.DISARMED, timeout=dl.left())
        assert s["failsafe"] == 0
        assert modes(c)[-3:] == [Mode.TRACKING, Mode.LANDING, Mode.DISARMED]
    # SIGTERM: the disarmed daemon exits at once, status 0.
    p.daemon.send_signal(signal.SIGTERM)
    assert p.daemon.wait(timeout=15) == 0, p.logs()


@needs_binaries
def test_streamed_setpoint_is_followed_and_its_loss_holds(spawn):
    dl = Deadline()
    # failsafe.setpoint_timeout, s of daemon time: lock-step runs up to ~5x faster than real
    # time here, and a loaded machine can keep this process off the CPU for 0.1-0.3 s.
    timeout = 2.0
    p = spawn(
        "stream",
        trajectory=False,
        config=f"[failsafe]\nsetpoint_timeout = {timeout}\n",
    )
    c = fpr.daemon.Client(root=p.root, subscribe=["fpr/motor_command"])
    try:
        s = c.wait_for(Mode.DISARMED, timeout=dl.left(), estimator=Estimator.READY | Estimator.DRIVER_CONNECTED)
        ground = np.array(s["q_x_m"])
        target = ground + [0.0, 0.3, 0.0, 0.3]
        # Bad setpoints: refused by the client (naming the field and value) ...
        with pytest.raises(fpr.ParameterError) as e:
            c.send_setpoint([target[0], math.nan, target[2], target[3]])
        assert e.value.field == "q_x_m[1]" and e.value.value == "NaN"
        with pytest.raises(fpr.DimensionError) as e:
            c.send_setpoint(target[:3])
        assert e.value.argument == "q_x_m"
        with pytest.raises(fpr.ParameterError) as e:
            c.send_setpoint(target, qd_x_m_s=[0, 0, math.inf, 0])
        assert e.value.field == "qd_x_m_s[2]"
        # ... or by the daemon, counted: unknown kind, no trajectory to select, stale seq.
        r0 = int(c.status()["rejected_requests"])
        c.publish("Setpoint", fm.record("Setpoint", kind=7, seq=2**62))
        c.select_trajectory()
        c.send_setpoint(target)  # accepted: the stream starts
        c.publish("Setpoint", fm.record("Setpoint", kind=fm.SetpointKind.STREAM, seq=5, q_x_m=ground))
        s = until(c, lambda s: s["rejected_requests"] >= r0 + 3, "3 refused setpoints", dl, 10)
        assert s["rejected_requests"] == r0 + 3

        sent = {"t": -math.inf, "q": target}

        def stream(pred, what, timeout=30.0, every=0.02):
            """Streams sent["q"] every `every` s of daemon time until pred(status)."""

            def step(s):
                if s["time_s"] - sent["t"] >= every:
                    c.send_setpoint(sent["q"])
                    sent["t"] = float(s["time_s"])
                return pred(s)

            return until(c, step, what, dl, timeout)

        stream(lambda s: True, "first setpoint")
        c.arm()
        stream(lambda s: s["mode"] == Mode.ARMED, "armed", 10)
        c.take_off()
        s = stream(lambda s: s["mode"] == Mode.TRACKING, "tracking")
        assert Mode.TAKE_OFF in modes(c)
        # The reference is the streamed setpoint; the robot gets there.
        s = stream(lambda s: s["reference_time_s"] > 2.5, "2.5 s on the stream")
        assert s["mode"] == Mode.TRACKING and s["failsafe"] == 0
        np.testing.assert_allclose(s["reference_q_x_m"], target, atol=1e-12)
        assert np.all(np.abs(s["q_x_m"] - target) < 0.05), s["q_x_m"] - target
        truth = p.truth_at(float(s["sensor_time_s"]))
        assert np.all(np.abs(truth - target) < 0.05), ("plant", truth - target)
        # A new setpoint 10 cm higher: followed.
        sent["q"] = target2 = target + [0.0, 0.1, 0.0, 0.1]
        t1 = float(s["time_s"])
        s = stream(lambda s: s["time_s"] > t1 + 2.5, "2.5 s on the new setpoint")
        assert s["mode"] == Mode.TRACKING and s["failsafe"] == 0
        np.testing.assert_allclose(s["reference_q_x_m"], target2, atol=1e-12)
        assert np.all(np.abs(s["q_x_m"] - target2) < 0.05), s["q_x_m"] - target2
        truth = p.truth_at(float(s["sensor_time_s"]))
        assert np.all(np.abs(truth - target2) < 0.05), ("plant", truth - target2)
        # The daemon flies: motor commands flow, in the tracking mode.
        cmds = c.receive_all("fpr/motor_command")
        assert cmds.dtype == fm.MotorCommand and len(cmds) > 0
        assert set(cmds["drone"]) == {0, 1} and np.all(cmds["rotor_rad_s"][-2:] > 0)
        assert cmds["mode"][-1] == Mode.TRACKING
        # Stop streaming: after setpoint_timeout the daemon holds the last reference.
        last = sent["t"]
        s = c.wait_for(Mode.HOLD, timeout=10, failsafe=Failsafe.SETPOINT_LOST)
        lost_after = s["time_s"] - last
        assert timeout < lost_after < timeout + 0.5, lost_after
        np.testing.assert_allclose(s["reference_q_x_m"], target2, atol=1e-9)
        # A setpoint loss never lands by itself: still holding 1.5 s later, in place.
        t2 = float(s["time_s"])
        s = until(c, lambda s: s["time_s"] > t2 + 1.5, "1.5 s of hold", dl)
        assert s["mode"] == Mode.HOLD and s["failsafe"] == Failsafe.SETPOINT_LOST
        assert np.all(np.abs(s["q_x_m"] - target2) < 0.05)
        truth = p.truth_at(float(s["sensor_time_s"]))
        assert np.all(np.abs(truth - target2) < 0.05), ("plant, holding", truth - target2)
        # The stream resumes: back to tracking, the loss is not latched.
        s = stream(lambda s: s["mode"] == Mode.TRACKING, "tracking again", 10)
        assert s["failsafe"] == 0
        c.land()
        s = c.wait_for(Mode.DISARMED, timeout=dl.left())
        assert modes(c) == [
            Mode.DISARMED,
            Mode.ARMED,
            Mode.TAKE_OFF,
            Mode.TRACKING,
            Mode.HOLD,
            Mode.TRACKING,
            Mode.LANDING,
            Mode.DISARMED,
        ]
    finally:
        c.close()
    with pytest.raises(fpr.DaemonError):
        c.status()


def test_client_errors_without_a_daemon():
    root = f"py{os.getpid()}_nodaemon"
    fpr.daemon.cleanup(root)
    try:
        with fpr.daemon.Client(root=root) as c:
            t = time.monotonic()
            with pytest.raises(fpr.DaemonTimeout) as e:
                c.status(timeout=0.05)
            assert time.monotonic() - t < 2.0
            assert isinstance(e.value, TimeoutError) and e.value.status is None
            assert root in str(e.value)
            with pytest.raises(fpr.DaemonTimeout):
                c.wait_for("tracking", timeout=0.01)
            with pytest.raises(fpr.ParameterError) as e:
                c.wait_for("flying", timeout=0.01)
            assert e.value.field == "mode"
            with pytest.raises(fpr.ParameterError) as e:
                c.status(timeout=-1)
            assert e.value.field == "timeout"
            with pytest.raises(fpr.ParameterError) as e:
                c.receive_all("fpr/imu")
            assert "subscribe" in str(e.value)
            with pytest.raises(fpr.ParameterError) as e:
                c.subscribe("fpr/status")
            assert e.value.field == "service"
            c.subscribe("fpr/imu", "fpr/mocap")
            assert c.receive_all("fpr/imu").shape == (0,)
            assert c.last_status is None and c.modes_seen == []
        assert c.closed
        with pytest.raises(fpr.DaemonError, match="closed"):
            c.arm()
        with pytest.raises(fpr.ParameterError) as e:
            fpr.daemon.Client(root=root, name="fpr-driver-py")
        assert e.value.field == "name"
        for bad in ["../etc", "", "a b", "x" * 65]:
            with pytest.raises(fpr.ParameterError) as e:
                fpr.daemon.Client(root=bad)
            assert e.value.field == "root"
            with pytest.raises(fpr.ParameterError):
                fpr.daemon.cleanup(bad)
    finally:
        fpr.daemon.cleanup(root)
    assert not Path(fm.ROOT_DIR, root).exists()


def test_waits_release_the_gil_and_honour_signals():
    """A wait lets other Python threads run, and a signal handler's exception (Ctrl-C:
    KeyboardInterrupt) ends it at once."""
    import threading

    root = f"py{os.getpid()}_signals"
    fpr.daemon.cleanup(root)

    class Interrupted(Exception):
        pass

    def handler(signum, frame):
        raise Interrupted

    try:
        with fpr.daemon.Client(root=root) as c:
            count = [0]
            stop = threading.Event()

            def spin():
                while not stop.is_set():
                    count[0] += 1

            t = threading.Thread(target=spin)
            t.start()
            try:
                # The spinner's pace while this thread sleeps (time.sleep releases the GIL) ...
                c0 = count[0]
                time.sleep(0.3)
                free = count[0] - c0
                # ... and during a wait: about the same when the wait releases the GIL; held,
                # the spinner would run only at the edges (a switch interval, 5 ms).
                c0 = count[0]
                with pytest.raises(fpr.DaemonTimeout):
                    c.status(timeout=0.3)
                during = count[0] - c0
            finally:
                stop.set()
                t.join()
            print("spinner during the wait vs free:", during, free)
            assert during > 0.25 * free, (during, free)
            old = signal.signal(signal.SIGINT, handler)
            try:
                # No limit, or one beyond what a Duration holds: only the signal ends the wait.
                for timeout in (None, 1e300):
                    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
                    timer.start()
                    t0 = time.monotonic()
                    with pytest.raises(Interrupted):
                        c.wait_for(Mode.TRACKING, timeout=timeout)
                    assert time.monotonic() - t0 < 5.0
                    timer.join()
            finally:
                signal.signal(signal.SIGINT, old)
    finally:
        fpr.daemon.cleanup(root)
