"""A process that records until it is killed or its file can grow no more (the recording
tests run it with ``sys.executable``): ``python record_proc.py PATH [FSIZE_LIMIT]``.

Each sample's pan is its index, so the reader can tell that what survived is a gap-free
prefix. With FSIZE_LIMIT the file size is capped (RLIMIT_FSIZE, SIGXFSZ ignored): a write
past it fails with EFBIG, as a full disk fails with ENOSPC; the process then prints the
recorder's stats as JSON and exits 0.
"""

from __future__ import annotations

import json
import resource
import signal
import sys
import time

import numpy as np

from recording.recorder import Recorder
from recording.records import HeadGeometry, JointSample, PointsSample, RunInfo


def main() -> int:
    path = sys.argv[1]
    if len(sys.argv) > 2:
        limit = int(sys.argv[2])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    rec = Recorder(path, geometry=HeadGeometry(), lossless=True, chunk_period_s=0.05)
    rec.record(RunInfo(0.0, "start", {"kind": "test"}))
    rng = np.random.default_rng(0)
    ids = tuple(f"object.o.{k}" for k in range(20))
    i = 0
    print("recording", flush=True)
    while True:
        t = i * 0.005
        if not rec.record(JointSample(t, ("pan", "tilt"), (float(i), 0.0), (0.0, 0.0))):
            break     # the writer stopped (the file cannot grow): report and leave
        # incompressible positions, so the chunks fill the file quickly
        rec.record(PointsSample(t, ids, rng.normal(size=(20, 3)), np.zeros(20),
                                np.zeros(20, dtype=bool)))
        i += 1
        time.sleep(0.001)
    stats = rec.close()
    print(json.dumps({"samples": i, **stats.to_dict()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
