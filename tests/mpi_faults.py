"""Fault injection for the distributed tests (check_mpi.py, check_mpi_ingest.py)."""
import os
import signal
import subprocess
import time


def kill_one_rank(cmd, env, settle=0.5, timeout=60, when=None):
    """Starts `cmd` (an mpirun line with two or more ranks), SIGKILLs its last rank once all
    have started, `when()` (polled every millisecond, up to 20 s) is true if given, and `settle`
    seconds passed, and waits for mpirun to end the rest.

    Returns (rc, seconds from the kill to mpirun's exit, whether a rank was killed); rc is None
    when mpirun did not end within `timeout` seconds (it is then killed)."""
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    for _ in range(200):
        time.sleep(0.05)
        pids = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True,
                              text=True).stdout.split()
        if len(pids) >= 2:
            victim = int(pids[-1])
            break
    if when is not None:
        deadline = time.time() + 20
        while not when() and time.time() < deadline and p.poll() is None:
            time.sleep(0.001)
    time.sleep(settle)
    t0 = time.time()
    if victim:
        os.kill(victim, signal.SIGKILL)
    try:
        p.communicate(timeout=timeout)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        p.kill()
        rc = None
    return rc, time.time() - t0, victim is not None
