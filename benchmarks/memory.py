"""``python -m benchmarks.memory -- CMD...``: run CMD, then print its wall time and peak RSS as JSON.

The last stdout line is ``{"wall_s": ..., "peak_rss_mb": ..., "returncode": ...}``;
CMD's own stdout comes before it. ru_maxrss of RUSAGE_CHILDREN is in KiB on Linux.
"""

import json
import resource
import subprocess
import sys
import time


def main(argv: list[str]) -> int:
    if argv[:1] == ["--"]:
        argv = argv[1:]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    sys.stdout.write(proc.stdout)
    if proc.stdout and not proc.stdout.endswith("\n"):
        sys.stdout.write("\n")
    print(json.dumps({"wall_s": wall, "peak_rss_mb": peak, "returncode": proc.returncode}))
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
