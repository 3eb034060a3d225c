#!/usr/bin/python3
"""The store as ordered lines "<table> <row>": the schema and user_version
first, then every table's rows ordered by its primary key, then by every
column. The columns that hold wall-clock times are left out, as in
tests/e2e/store_dump.h (schema_migrations.applied_at, sessions.created_at,
jobs.started_at, jobs.updated_at). SQLite reads the file, not the workbench.

    scripts/store_dump.py labels.db > dump.txt
"""
import sqlite3
import sys

TIME_COLUMNS = {"schema_migrations.applied_at", "sessions.created_at", "jobs.started_at", "jobs.updated_at"}


def dump(path):
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    yield f"user_version {db.execute('PRAGMA user_version').fetchone()[0]}"
    for kind, name, sql in db.execute("SELECT type, name, sql FROM sqlite_schema ORDER BY type, name"):
        yield f"schema {kind} {name} {sql}"
    tables = [r[0] for r in db.execute("SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name")]
    for table in tables:
        info = db.execute(f'PRAGMA table_info("{table}")').fetchall()
        cols = [c[1] for c in info if f"{table}.{c[1]}" not in TIME_COLUMNS]
        key = [c[1] for c in sorted(info, key=lambda c: c[5]) if c[5]]
        order = ", ".join([f'"{k}"' for k in key] + [str(i + 1) for i in range(len(cols))])
        listed = ", ".join(f'"{c}"' for c in cols)
        for row in db.execute(f'SELECT {listed} FROM "{table}" ORDER BY {order}'):
            yield table + " " + " ".join(repr(v) for v in row)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: store_dump.py STORE")
    for line in dump(sys.argv[1]):
        print(line)
