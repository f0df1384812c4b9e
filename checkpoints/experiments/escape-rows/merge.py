#!/usr/bin/env python3
"""Add a retrained run's stall-escape rows to the committed log of the same run.

usage: merge.py COMMITTED.csv RETRAINED.csv OUT.csv

A retrain with the same recipe and seed learns the same (docs/experiments.md, 2026-12-25):
its episode and evaluation rows must equal the committed log's in every column but
steps_per_s, or nothing is written. OUT is then the committed log with the retrain's
"eval_cell" and "eval_cell_escape" rows after each committed "eval" row of the same step,
and its "eval_escape" rows (the escape's current rule) in place of the committed ones. The
inserted rows take the committed row's steps_per_s; "valid" rows stay the committed ones
(the retrain validated on one start only).
"""
import csv
import sys


def rows(path):
    with open(path, newline="") as f:
        r = list(csv.reader(f))
    return r[0], r[1:]


def main(committed, retrained, out):
    head, old = rows(committed)
    head2, new = rows(retrained)
    if head != head2:
        sys.exit(f"headers differ: {head} / {head2}")
    kind, step, sps = head.index("kind"), head.index("step"), head.index("steps_per_s")
    same = lambda r: [v for i, v in enumerate(r) if i != sps]
    checked = ("demo", "episode", "eval")
    a = [same(r) for r in old if r[kind] in checked]
    b = [same(r) for r in new if r[kind] in checked]
    if a != b[: len(a)] or len(a) != len(b):
        first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        sys.exit(f"the runs differ from row {first} of {len(a)}: {a[first:first+1]} / {b[first:first+1]}")
    by = {(r[kind], r[step]): r for r in new}
    merged = []
    for r in old:
        if r[kind] == "eval_escape":
            continue
        merged.append(r)
        if r[kind] == "eval":
            for k in ("eval_cell", "eval_cell_escape", "eval_escape"):
                extra = list(by[(k, r[step])])
                extra[sps] = r[sps]
                merged.append(extra)
    with open(out, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        w.writerows(merged)
    print(f"{out}: {len(merged)} rows ({len(merged) - len(old)} more than {committed})")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
