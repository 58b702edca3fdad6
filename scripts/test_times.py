#!/usr/bin/env python3
"""The slowest tests and each test binary's wall time, as Markdown, from the
events scripts/test.sh writes with CLOTHBENCH_TEST_TIMES set (libtest's
JSON events, each with the binary it came from, and one `binary` record a
binary with its wall time)."""
import json
import sys

tests, binaries, failed, ignored = [], [], [], 0
with open(sys.argv[1]) as f:
    for line in f:
        e = json.loads(line)
        if e.get("type") == "binary":
            binaries.append((e["wall_ms"] / 1000.0, e["binary"]))
        elif e.get("type") == "test" and e.get("event") in ("ok", "failed"):
            tests.append((float(e.get("exec_time", 0.0)), e["binary"], e["name"]))
            if e["event"] == "failed":
                failed.append(f'{e["binary"]}::{e["name"]}')
        elif e.get("type") == "test" and e.get("event") == "ignored":
            ignored += 1

total = sum(t for t, _ in binaries)
print(f"{len(tests)} tests run in {len(binaries)} binaries, one binary at a time: {total:.0f} s of wall time; {ignored} ignored; {len(failed)} failed{': ' + ', '.join(failed) if failed else ''}.")
print()
print("Slowest tests (each with the others of its binary running beside it on their test threads):")
print()
print("| s | binary | test |")
print("|---|---|---|")
for t, b, n in sorted(tests, reverse=True)[:10]:
    print(f"| {t:.1f} | {b} | {n} |")
print()
print("Binaries over 10 s of wall time:")
print()
print("| s | binary |")
print("|---|---|")
for t, b in sorted(binaries, reverse=True):
    if t >= 10:
        print(f"| {t:.0f} | {b} |")
