"""Fuzz the parsers with mutated copies of the real sample files and count the outcomes.

For each parser, N inputs (``tests.fuzz.corpus.input_for``: the same inputs on every run)
are parsed one at a time in worker processes, each with a time limit (a worker that does
not answer in time is killed and the input counted as a hang) and a memory limit
(``resource.setrlimit(RLIMIT_AS)``: the worker's size after its imports plus the budget).
Outcomes per parser:

* accepted -- the parser returned and the result passed the target's checks;
* invalid -- the parser returned a result that fails its checks (NaN, rows that do not sum
  to one, sizes beyond the stated bounds...);
* typed -- the parser raised a ``bayesprog.errors.BayesProgError``;
* untyped -- any other exception (the most frequent types are listed);
* hangs -- no answer within the time limit;
* crashes -- the worker died (signal, out of memory).

    python benchmarks/fuzz_parsers.py [--inputs 10000] [--parsers read_pomdp carmen ...]
        [--workers 2] [--timeout 10] [--memory-gib 4] [--examples 3]

Needs ../shared/data beside the checkout (the .pomdp, BIF and CARMEN seeds).  Run it niced
on a shared machine: ``nice -n 10 python benchmarks/fuzz_parsers.py``.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import multiprocessing as mp
import multiprocessing.connection
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # the checkout's packages, not an installed copy

PARSER_MODULES = (
    "bayesprog.interop",
    "bayesprog.pomdp_format",
    "fingerprint_slam.fingerprint",
    "fingerprint_slam.io.carmen",
    "fingerprint_slam.io.mapfile",
    "fingerprint_slam.sim.world_file",
)
OUTCOMES = ("accepted", "invalid", "typed", "untyped", "hangs", "crashes")


def _vm_bytes() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _worker(conn, names: list[str], memory_bytes: int, folder: str) -> None:
    """Serve (target, index) requests: build the input, parse it, answer the outcome."""
    import resource

    from bayesprog.errors import BayesProgError
    from tests.fuzz.corpus import TARGETS, Invalid

    for name in names:  # load the seeds and import the parsers before the memory limit
        TARGETS[name].seeds()
    for module in PARSER_MODULES:
        importlib.import_module(module)
    from tests.fuzz.corpus import input_for

    limit = _vm_bytes() + memory_bytes
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    conn.send("ready")

    while True:
        try:
            request = conn.recv()
        except EOFError:
            return
        if request is None:
            return
        name, index = request
        target = TARGETS[name]
        _, _, data = input_for(target, index)
        path = Path(folder) / f"input-{os.getpid()}{target.suffix}"
        path.write_bytes(data)
        try:
            result = target.read(path)
            target.check(result)
        except Invalid as invalid:
            answer = ("invalid", "Invalid", str(invalid)[:300])
        except BayesProgError as error:
            answer = ("typed", type(error).__name__, str(error)[:300])
        except Exception as error:  # counting every escape is the point
            answer = ("untyped", type(error).__name__, str(error)[:300])
        else:
            answer = ("accepted", "", "")
        del data
        conn.send(answer)


class Pool:
    """Worker processes answering one input at a time, restarted after a hang or crash."""

    def __init__(self, size: int, names: list[str], memory_bytes: int, folder: str) -> None:
        self.ctx = mp.get_context("spawn")
        self.args = (names, memory_bytes, folder)
        self.slots = [self._start() for _ in range(size)]

    def _start(self):
        """A new worker, once it has imported the parsers (its start is not timed)."""
        parent, child = self.ctx.Pipe()
        process = self.ctx.Process(target=_worker, args=(child, *self.args), daemon=True)
        process.start()
        child.close()
        if not parent.poll(600) or parent.recv() != "ready":
            raise RuntimeError("a fuzz worker did not start within 600 s")
        return [process, parent, None, 0.0]  # process, pipe, request, started

    def run(self, requests, timeout: float):
        """Yield (request, outcome, exception type, message) for every request."""
        pending = collections.deque(requests)
        busy = 0
        while pending or busy:
            for slot in self.slots:
                if slot[2] is None and pending:
                    slot[2], slot[3] = pending.popleft(), time.monotonic()
                    slot[1].send(slot[2])
                    busy += 1
            waiting = [s[1] for s in self.slots if s[2] is not None]
            ready = multiprocessing.connection.wait(waiting, 0.05)
            now = time.monotonic()
            for k, slot in enumerate(self.slots):
                process, conn, request, started = slot
                if request is None:
                    continue
                answer = None
                if conn in ready:
                    try:
                        answer = conn.recv()
                    except (EOFError, OSError):
                        process.join(5)
                        answer = ("crashes", f"exit {process.exitcode}", "the worker died")
                        self.slots[k] = self._restart(slot)
                elif now - started > timeout:
                    answer = ("hangs", "", f"no answer in {timeout} s")
                    self.slots[k] = self._restart(slot)
                elif not process.is_alive():
                    answer = ("crashes", f"exit {process.exitcode}", "the worker died")
                    self.slots[k] = self._restart(slot)
                if answer is not None:
                    busy -= 1
                    if self.slots[k] is slot:
                        slot[2] = None
                    yield (request, *answer)

    def _restart(self, slot):
        process = slot[0]
        if process.is_alive():
            process.kill()
        process.join(5)
        slot[1].close()
        return self._start()

    def close(self) -> None:
        for process, conn, _, _ in self.slots:
            try:
                conn.send(None)
            except OSError:
                pass
            process.join(5)
            if process.is_alive():
                process.kill()


def main(argv: list[str] | None = None) -> int:
    from tests.fuzz.corpus import TARGETS, input_for

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=10_000, help="inputs per parser")
    parser.add_argument("--parsers", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds per input")
    parser.add_argument("--memory-gib", type=float, default=4.0,
                        help="address space a worker may add after its imports, GiB")
    parser.add_argument("--examples", type=int, default=3,
                        help="untyped/invalid/hang examples shown per parser")
    args = parser.parse_args(argv)

    table = {}
    examples: dict[str, list[str]] = collections.defaultdict(list)
    kinds: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    with tempfile.TemporaryDirectory(prefix="fuzz-parsers-") as folder:
        for name in args.parsers:
            counts = collections.Counter({k: 0 for k in OUTCOMES})
            started = time.monotonic()
            pool = Pool(args.workers, [name], int(args.memory_gib * 2**30), folder)
            try:
                for (_, index), outcome, kind, message in pool.run(
                    ((name, i) for i in range(args.inputs)), args.timeout
                ):
                    counts[outcome] += 1
                    done = sum(counts.values())
                    if done % 1000 == 0:
                        print(f"  {name}: {done} inputs, {dict(counts)}", file=sys.stderr,
                              flush=True)
                    if outcome in ("untyped", "crashes", "invalid"):
                        kinds[name][kind] += 1
                    if outcome not in ("accepted", "typed") and \
                            len(examples[name]) < args.examples:
                        seed, ops, _ = input_for(TARGETS[name], index)
                        examples[name].append(
                            f"  #{index} {outcome} {kind}: {message[:160]!r}\n"
                            f"     seed {seed.name}, ops {[(k, round(p, 4), c) for k, p, c in ops]}"
                        )
            finally:
                pool.close()
            table[name] = (counts, time.monotonic() - started)
            print(f"{name}: {dict(counts)} in {table[name][1]:.0f} s", file=sys.stderr, flush=True)

    print(f"\n{args.inputs} mutated inputs per parser, {args.workers} workers, "
          f"{args.timeout:g} s and +{args.memory_gib:g} GiB per input")
    header = f"{'parser':<26}" + "".join(f"{k:>10}" for k in OUTCOMES) + f"{'seconds':>10}"
    print(header)
    print("-" * len(header))
    for name, (counts, seconds) in table.items():
        print(f"{name:<26}" + "".join(f"{counts[k]:>10}" for k in OUTCOMES) + f"{seconds:>10.0f}")
    for name in table:
        if kinds[name]:
            shown = ", ".join(f"{k} {n}" for k, n in kinds[name].most_common(6))
            print(f"\n{name}: untyped / invalid / crash types: {shown}")
        if examples[name]:
            print(f"{name}: examples\n" + "\n".join(examples[name]))
    bad = sum(c[k] for c, _ in table.values() for k in ("invalid", "untyped", "hangs", "crashes"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
