"""Per-subtask replay results split by context (the subtasks the episode did before), from the per-attempt records of
`skill_replay.py --per-subtask --json F`. argv: F [SUBTASK ...]; prints attempts, raw, skills, priors per context."""
import json
import sys
from collections import defaultdict

attempts = json.load(open(sys.argv[1]))["subtasks"]["attempts"]
only = set(sys.argv[2:])
table = defaultdict(lambda: [0, 0, 0, 0])
for a in attempts:
    if only and a["subtask"] not in only:
        continue
    row = table[(a["subtask"], " > ".join(a["after"]) or "-")]
    row[0] += 1
    for i, key in enumerate(("raw", "skills", "priors"), start=1):
        row[i] += a[key]
print("subtask | done before | attempts | raw | skills | priors alone")
for (subtask, after), (n, *hits) in sorted(table.items()):
    print(f"{subtask} | {after} | {n} | " + " | ".join(f"{h / n:.2f}" for h in hits))
