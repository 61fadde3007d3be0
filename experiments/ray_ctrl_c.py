"""Ctrl-C on ``crowrow leaderboard --quick --backend ray``, as a terminal sends it.

Starts the command in its own process group, waits until ``--after`` episodes (default
4) have finished on the progress bar, sends SIGINT to the whole group (the driver and
the local Ray's processes, as a terminal's Ctrl-C does), and prints the exit status,
the seconds it took to exit, and what ``leaderboard.json`` says (incomplete, missing,
errors).

``python experiments/ray_ctrl_c.py [--out /tmp/lb_ctrl_c] [--after 4] [--address HOST:PORT]``
(with ``--address``, ``ray status`` afterwards shows whether the cluster's CPUs are
free again).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "lb_ctrl_c")
    p.add_argument("--after", type=int, default=4, help="episodes to wait for")
    p.add_argument("--address", default=None,
                   help="a running Ray cluster to join (default: a local Ray)")
    args = p.parse_args()
    log_path = args.out.with_suffix(".log")
    with log_path.open("w") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "crowrow_env", "leaderboard", "--quick", "--backend", "ray",
             "--out", str(args.out),
             *(["--address", args.address] if args.address else [])],
            stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True,  # its own group, with SIGINT at its default
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        done = 0
        t0 = time.time()
        while done < args.after and proc.poll() is None and time.time() - t0 < 600:
            time.sleep(0.5)
            counts = [int(m) for m in re.findall(r" (\d+)/\d+ \[", log_path.read_text())]
            done = max(counts, default=0)
        t1 = time.time()
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=300)
    print(f"SIGINT after {done} episode(s); exit status {rc}, {time.time() - t1:.1f} s later")
    table = json.loads((args.out / "leaderboard.json").read_text())
    print(f"leaderboard.json: incomplete={table['incomplete']}, "
          f"{len(table['missing'])} missing, {len(table['errors'])} errors "
          f"(log: {log_path})")


if __name__ == "__main__":
    main()
