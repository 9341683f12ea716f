"""Fingerprint of a study folder's results: sha256 of every done trial's metrics (sorted by subject,
condition, practice and metric name; wall_time and the clock-time fields left out), so a rerun of a
study can be compared with a stored one (docs/study.md, "Stored studies").

    python tools/study_metrics_hash.py DIR [DIR ...]
"""

from __future__ import annotations

import hashlib
import sqlite3
import sys
from pathlib import Path

SKIPPED = {"wall_time"}  # differs between machines and runs


def metrics_hash(folder: Path) -> tuple[str, int]:
    conn = sqlite3.connect(f"file:{folder / 'study.sqlite'}?mode=ro", uri=True)
    try:
        rows = conn.execute(
            "SELECT t.subject, t.condition, t.practice, m.name, m.type, m.value, m.text FROM trials t "
            "JOIN metrics m ON m.trial_id = t.id WHERE t.status = 'done' "
            "ORDER BY t.subject, t.condition, t.practice, m.name").fetchall()
        trials = conn.execute("SELECT COUNT(*) FROM trials WHERE status = 'done'").fetchone()[0]
    finally:
        conn.close()
    digest = hashlib.sha256()
    for row in rows:
        if row[3] in SKIPPED:
            continue
        value = "" if row[5] is None else repr(float(row[5]))
        digest.update(f"{row[0]}|{row[1]}|{row[2]}|{row[3]}|{row[4]}|{value}|{row[6] or ''}\n".encode())
    return digest.hexdigest(), int(trials)


def main(argv: list[str]) -> int:
    if not argv:
        print("usage: python tools/study_metrics_hash.py DIR [DIR ...]", file=sys.stderr)
        return 2
    for name in argv:
        folder = Path(name)
        if not (folder / "study.sqlite").is_file():
            print(f"{name}: error: no study.sqlite", file=sys.stderr)
            return 2
        digest, trials = metrics_hash(folder)
        print(f"{digest}  {trials} trials  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
