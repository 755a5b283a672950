"""Reading a dVRK ROS bag: a two-arm recording at 100 Hz with every topic the reader uses
(measured_cp, local/measured_cp and measured_js per arm), the set-up joints' RCM at 10 Hz and
tool_type, 30 minutes by default: about a million messages.

The motion is the sample operator_a's training motion, laid end to end and replayed at 100 Hz
from a fixed set-up. Writing is not timed. Reading (logs.load: the bag read, the frame fixed,
the recording placed) runs in a fresh process of its own, so its peak RSS is the reading's.
``--pad-mb`` adds a camera topic (compressed images at 30 Hz, skipped by the reader) until
the bag is that large. Prints

    bag: N messages in T s (R messages/s), peak RSS M MB, samples kept K of N

Run: python bench/bench_bag.py [--storage mcap|sqlite3|ros1] [--minutes 30] [--pad-mb 1024]
"""

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app import bagwrite, logs
from app.logs.recording import Trajectory
from app.resources import SAMPLE_LOGS

RATE_HZ = 100.0
SUJ_RATE_HZ = 10.0
PLACEMENTS = {"left": (-0.02, 0.03, np.radians(-30.0), 0.13), "right": (-0.02, -0.03, np.radians(210.0), 0.13)}
TOOLS = {"left": "LARGE_NEEDLE_DRIVER:400006[..]", "right": "LARGE_NEEDLE_DRIVER:400006[..]"}
IMAGE_HZ = 30.0
IMAGE = "sensor_msgs/msg/CompressedImage"


def motion(minutes: float) -> dict:
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    n = int(minutes * 60 * RATE_HZ)
    out = {}
    for arm, t in rec.arms.items():
        idx = np.arange(n) % len(t)
        out[arm] = Trajectory(np.arange(n) / RATE_HZ, t.positions[idx], t.rotations[idx])
    return out


def image(size: int, ros1: bool) -> bytes:
    """One serialised CompressedImage of about ``size`` bytes (its stamp left at zero)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="camera",
                                      **({"seq": 0} if ros1 else {}))
    msg = T[IMAGE](header=header, format="jpeg", data=np.random.default_rng(0).integers(0, 256, size, np.uint8))
    return bytes((store.serialize_ros1 if ros1 else store.serialize_cdr)(msg, IMAGE))


def write(path: Path, minutes: float, storage: str, pad_mb: float) -> int:
    """Write the bag; the number of messages of the topics the reader uses."""
    topics, _ = bagwrite.motion_topics(motion(minutes), PLACEMENTS, suj_rate_hz=SUJ_RATE_HZ, tools=TOOLS)
    n = sum(len(t.recv_ns) for t in topics)
    if pad_mb:
        ours = 0.9 * n * 110  # about a message's bytes, with the container's
        frames = int(minutes * 60 * IMAGE_HZ)
        size = max(int((pad_mb * 2**20 - ours) / frames), 64)
        recv = bagwrite.EPOCH_NS + np.round(np.arange(frames) / IMAGE_HZ * 1e9).astype(np.int64)
        topics.append(bagwrite.Topic("/camera/left/image_raw/compressed", IMAGE, recv, recv,
                                     payload=image(size, storage == "ros1")))
    bagwrite.write_topics(path, topics, ros1=storage == "ros1", storage="mcap" if storage == "ros1" else storage)
    return n


def read(path: str) -> None:
    """In a process of its own: load the bag, print what the parent reports."""
    t0 = time.perf_counter()
    rec = logs.load(path)
    dt = time.perf_counter() - t0
    kept = sum(k for k, _ in rec.samples.values())
    of = sum(n for _, n in rec.samples.values())
    assert rec.frame == "exact", rec.frame
    print(json.dumps({"seconds": dt, "kept": kept, "of": of, "peak_mb": peak_rss_mb(), "rows": rec.rows_read}))


def peak_rss_mb() -> float:
    """This process's peak RSS [MB]: Linux's VmHWM, which starts anew at exec (ru_maxrss keeps
    the high-water mark of the process it was forked from: here, the writer's)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--storage", choices=("mcap", "sqlite3", "ros1"), default="mcap")
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--pad-mb", type=float, default=0.0, help="add a camera topic until the bag is this large")
    ap.add_argument("--read", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.read:
        return read(args.read)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / ("bag.bag" if args.storage == "ros1" else "bag")
        t0 = time.perf_counter()
        n = write(path, args.minutes, args.storage, args.pad_mb)
        files = [path] if path.is_file() else list(path.iterdir())
        size = sum(f.stat().st_size for f in files) / 2**20
        print(f"written: {n} messages of the reader's topics, {size:.0f} MB, in {time.perf_counter() - t0:.1f} s "
              f"({args.storage})")
        got = subprocess.run([sys.executable, __file__, "--read", str(path)], capture_output=True, text=True)
        if got.returncode:
            sys.exit(got.stderr)
        r = json.loads(got.stdout.strip().splitlines()[-1])
        print(f"bag: {r['rows']} messages in {r['seconds']:.1f} s ({r['rows'] / r['seconds']:,.0f} messages/s), "
              f"peak RSS {r['peak_mb']:.0f} MB, samples kept {r['kept']} of {r['of']}")


if __name__ == "__main__":
    main()
