"""How long a vizlf command takes to end after ``kill -TERM``/``-INT``.

:func:`interrupt` starts a command in its own process group (the signal
reaches it alone, as ``kill PID`` does), waits for a line of its output (or
for a child process) that says it is inside the work, sends the signal and
measures, from the kill to the exit as the parent sees it, with the
command's own timestamps (``VIZLF_SIGNAL_TRACE``, :func:`vizlf._signals.trace`):
the signal's arrival in the process and its ``exit_now``.  It also lists
the descendants alive at the kill and which of them outlived the command.

Run as a script it runs ``test_signals.py`` ``--repeats`` times, each
:func:`check` logging its measurement, and prints per case the medians of
where the time goes (kill to arrival, to ``exit_now``, to the exit) and
writes them as JSON::

    python -m tests.hard_cases._latency [--repeats N] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tests._support import ROOT, child_env

#: Seconds from the kill to the exit that the issue allows.
LIMIT_S = 1.0
#: Above this one-minute load average (2 cores) a measurement is retried.
BUSY_LOAD = 4.0
#: The wall time allowed on a machine still busy after the retry.
BUSY_LIMIT_S = 3.0


@dataclass
class Result:
    pid: int
    code: int | None
    stderr: str
    wall_s: float  # kill -> exit seen by the parent
    arrival_s: float | None  # kill -> the process's watcher read the signal
    exit_s: float | None  # kill -> the process's exit_now
    load: float  # one-minute load average at the kill
    descendants: list[int] = field(default_factory=list)
    survivors: list[int] = field(default_factory=list)

    def summary(self) -> str:
        def ms(x):
            return "-" if x is None else f"{x * 1000:6.0f}"
        return (f"exit {self.code}  wall {ms(self.wall_s)} ms  arrival {ms(self.arrival_s)} ms  "
                f"exit_now {ms(self.exit_s)} ms  load {self.load:.1f}  "
                f"children {len(self.descendants)} left {len(self.survivors)}")


def descendants(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (children first)."""
    out, todo = [], [pid]
    while todo:
        kids = subprocess.run(["pgrep", "-P", str(todo.pop())], capture_output=True,
                              text=True).stdout.split()
        out += map(int, kids)
        todo += map(int, kids)
    return [p for p in out if not gone(p)]


def gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True


def interrupt(args, sig, *, ready: str | None = None, children: int = 0,
              after: float = 0.3, env_extra=None, ignore_sigint=False, cwd=None,
              timeout=120.0) -> Result:
    """Run ``vizlf ARGS``; once ``ready`` is in its stderr and it has at least
    ``children`` descendants, wait ``after`` seconds, send ``sig`` to it
    alone and measure (module docs)."""
    trace = Path(tempfile.mkstemp(prefix="vizlf-trace-")[1])
    err = tempfile.TemporaryFile(mode="w+")
    env = child_env(extra={"VIZLF_SIGNAL_TRACE": str(trace), "PYTHONUNBUFFERED": "1",
                           **(env_extra or {})})

    def preexec():
        os.setpgrp()
        if ignore_sigint:  # what a shell gives a background job
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    p = subprocess.Popen([sys.executable, "-m", "vizlf", *map(str, args)], env=env,
                         cwd=cwd or ROOT, stdout=err, stderr=err,
                         preexec_fn=preexec)
    try:
        deadline = time.monotonic() + timeout
        while True:
            err.seek(0)
            text = err.read()
            if p.poll() is not None:
                raise AssertionError(f"ended before the signal ({p.returncode}): {text[-2000:]}")
            if (ready is None or ready in text) and len(descendants(p.pid)) >= children:
                break
            if time.monotonic() > deadline:
                raise AssertionError(f"never ready ({ready!r}): {text[-2000:]}")
            time.sleep(0.02)
        time.sleep(after)
        kids = descendants(p.pid)
        load = os.getloadavg()[0]
        t0 = time.monotonic()
        os.kill(p.pid, sig)
        try:
            code = p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            code = None
        wall = time.monotonic() - t0
        time.sleep(0.2)  # the kernel delivers PDEATHSIG at the exit; let it act
        survivors = [k for k in kids if not gone(k)]
        err.seek(0)
        text = err.read()
        stamps = {}
        for line in trace.read_text().splitlines():
            when, pid, event = line.split(" ", 2)
            if int(pid) == p.pid:
                stamps.setdefault(event.split()[0], float(when) - t0)
        return Result(p.pid, code, text, wall, stamps.get("signal"), stamps.get("exit"), load,
                      kids, survivors)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for k in descendants(p.pid):
            with _suppress():
                os.kill(k, signal.SIGKILL)
        trace.unlink(missing_ok=True)
        err.close()


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], OSError)


def measured(run) -> Result:
    """``run()`` (an :func:`interrupt`), once more when it missed the limit on a
    busy machine (load average above :data:`BUSY_LOAD`): the second tells
    whether the command or the machine was slow."""
    result = run()
    if result.wall_s > LIMIT_S and result.load > BUSY_LOAD:
        result = run()
    return result


def check(result: Result, code: int) -> None:
    """The contract: exit ``code``, ``vizlf: interrupted`` and no traceback,
    no descendant left, ``exit_now`` reached, and within :data:`LIMIT_S` of
    the kill; on a busy machine (load above :data:`BUSY_LOAD` at the kill,
    after :func:`measured`'s retry) the process's own part (the signal's
    arrival to its exit, as it logged them) is held to the limit instead,
    and the wall time to :data:`BUSY_LIMIT_S`."""
    log = os.environ.get("VIZLF_LATENCY_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(json.dumps({"case": os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0],
                                 **asdict(result), "stderr": ""}) + "\n")
    assert result.code == code, (result.code, result.stderr[-3000:])
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert "vizlf: interrupted" in result.stderr, result.stderr[-3000:]
    assert not result.survivors, f"left running: {result.survivors}"
    assert result.exit_s is not None, "no exit_now: the interpreter's teardown ran"
    if result.load > BUSY_LOAD:
        assert result.arrival_s is not None
        assert result.exit_s - result.arrival_s <= LIMIT_S, result.summary()
        assert result.wall_s <= BUSY_LIMIT_S, result.summary()
    else:
        assert result.wall_s <= LIMIT_S, result.summary()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Signal latency of vizlf commands.")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None, metavar="FILE")
    args = parser.parse_args(argv)
    log = Path(tempfile.mkstemp(prefix="vizlf-latency-", suffix=".jsonl")[1])
    try:
        for _ in range(args.repeats):
            subprocess.run([sys.executable, "-m", "pytest", "-q",
                            str(Path(__file__).with_name("test_signals.py"))], cwd=ROOT,
                           env=dict(os.environ, VIZLF_LATENCY_LOG=str(log)), check=False)
        runs = [json.loads(line) for line in log.read_text().splitlines()]
    finally:
        log.unlink(missing_ok=True)
    rows = {}
    for r in runs:
        rows.setdefault(r["case"].split("::", 1)[1], []).append(r)

    def median(values):
        values = [v for v in values if v is not None]
        return statistics.median(values) if values else None

    table = [{"case": case, "runs": len(rs), "load": median([r["load"] for r in rs]),
              **{key: median([r[key] for r in rs]) for key in ("arrival_s", "exit_s", "wall_s")},
              "max_wall_s": max(r["wall_s"] for r in rs)} for case, rs in rows.items()]
    print(f"{'case':70} {'runs':>4} {'load':>5} {'arrival':>8} {'exit_now':>8} "
          f"{'exit':>8} {'max':>8}  (medians, ms after the kill)")
    for row in table:
        ms = ["-" if row[k] is None else f"{row[k] * 1000:.0f}"
              for k in ("arrival_s", "exit_s", "wall_s", "max_wall_s")]
        print(f"{row['case']:70} {row['runs']:>4} {row['load']:>5.1f} "
              + " ".join(f"{m:>8}" for m in ms))
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
