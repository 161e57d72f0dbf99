"""Summarise a test-suite timeline (tests/conftest.py's JAXFF_TEST_TIMELINE aid): each xdist
worker's end (its last finish after the first start, wall seconds), busy wall and CPU seconds,
then the xdist groups and the tests, longest first (wall seconds), with their CPU seconds and
the JAX programs they compiled and read from the persistent cache.

    JAXFF_TEST_TIMELINE=/tmp/tl.txt python -m pytest
    python tools/suite_timeline.py /tmp/tl.txt [--groups 40] [--tests 20]

In an xdist run the controller's copies of the lines ("main") are left out. Lines of the earlier formats
("worker kind wall nodeid", and "worker kind wall cpu nodeid" of 24 Dec 2026) count 0 for the
columns they lack."""

import argparse
import collections


def group_of(nodeid):
    """The xdist group tests/conftest.py gives a test: its file's stem, or notebook-NAME."""
    stem = nodeid.split("::")[0].rsplit("/", 1)[-1].removesuffix(".py")
    if stem == "test_notebooks" and "[" in nodeid:
        return "notebook-" + nodeid.split("[", 1)[1].rstrip("]")
    return stem


def _number(word):
    try:
        float(word)
    except ValueError:
        return False
    return True


def read(path):
    """{nodeid: (worker, wall start, [wall, cpu, compiles, compile_s, hits])} from a timeline file:
    the differences between each test's finish and start lines."""
    start, tests = {}, {}
    lines = [line.rstrip("\n").split(" ", 2) for line in open(path) if line.strip()]
    xdist = any(worker != "main" for worker, _, _ in lines)
    for worker, kind, rest in lines:
        if xdist and worker == "main":
            continue
        words = rest.split(" ")
        k = 0
        while k < min(len(words) - 1, 5) and _number(words[k]):
            k += 1
        values = [float(w) for w in words[:k]] + [0.0] * (5 - k)
        nodeid = " ".join(words[k:])
        if kind == "start":
            start[nodeid] = values
        elif nodeid in start:
            first = start.pop(nodeid)
            tests[nodeid] = (worker, first[0], [b - a for a, b in zip(first, values)])
    return tests


def main():
    p = argparse.ArgumentParser()
    p.add_argument("path")
    p.add_argument("--groups", type=int, default=40)
    p.add_argument("--tests", type=int, default=20)
    a = p.parse_args()
    tests = read(a.path)
    t0 = min(w0 for _, w0, _ in tests.values())
    workers = collections.defaultdict(list)
    for worker, w0, d in tests.values():
        workers[worker].append((w0, d))
    for worker, rows in sorted(workers.items()):
        end = max(w0 + d[0] for w0, d in rows) - t0
        busy, cpu = (sum(d[i] for _, d in rows) for i in (0, 1))
        print(f"{worker}: {len(rows)} tests, ends at {end:.1f} s, busy {busy:.1f} s wall, {cpu:.1f} s CPU")
    total = [sum(d[i] for _, _, d in tests.values()) for i in range(5)]
    print(
        f"all: {total[0]:.1f} s wall, {total[1]:.1f} s CPU, {total[2]:.0f} compilations "
        f"({total[3]:.1f} s), {total[4]:.0f} cache hits"
    )
    head = f"{'wall':>7s} {'CPU':>7s} {'comp':>5s} {'comp_s':>6s} {'hits':>5s}"
    groups = collections.defaultdict(lambda: [[0.0] * 5, "", 1e300, 0.0])
    for nodeid, (worker, w0, d) in tests.items():
        g = groups[group_of(nodeid)]
        g[0] = [x + y for x, y in zip(g[0], d)]
        g[1] = worker
        g[2] = min(g[2], w0 - t0)
        g[3] = max(g[3], w0 + d[0] - t0)
    print(f"\n{'group':34s} {head} worker  [from - to]")
    for name, (d, worker, lo, hi) in sorted(groups.items(), key=lambda kv: -kv[1][0][0])[: a.groups]:
        print(
            f"{name:34s} {d[0]:7.1f} {d[1]:7.1f} {d[2]:5.0f} {d[3]:6.1f} {d[4]:5.0f} {worker:6s}  [{lo:6.1f} - {hi:6.1f}]"
        )
    print(f"\n{head} test")
    for nodeid, (_, _, d) in sorted(tests.items(), key=lambda kv: -kv[1][2][0])[: a.tests]:
        print(f"{d[0]:7.1f} {d[1]:7.1f} {d[2]:5.0f} {d[3]:6.1f} {d[4]:5.0f} {nodeid}")


if __name__ == "__main__":
    main()
