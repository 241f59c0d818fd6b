"""Write the JSON Schema of every schema-described input table into docs/formats.md, between
the markers ``<!-- schema:NAME -->`` and ``<!-- /schema:NAME -->`` (tests/test_schema.py checks
that the file is current).

    python tools/render_schemas.py          # rewrite docs/formats.md
    python tools/render_schemas.py --check  # exit 1 if it is out of date
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FORMATS = ROOT / "docs" / "formats.md"


#: whole files (not tables of a file): their schema's title
TITLES = {"network": "network TOML (a random network)", "lattice": "network TOML (a [lattice])",
          "filaments": "semiflex-filaments JSON (version 1)"}


def tables() -> dict:
    """name → (Table subclass) of every table described by semiflex.schema."""
    from semiflex.kinetics.checkpoint import CheckpointScalars
    from semiflex.protocols.creep import CreepTable
    from semiflex.protocols.rheology import RheologyTable
    from semiflex.study import StudyTable
    from semiflex.study_tasks import TASKS

    from semiflex.config import LatticeFile, NetworkFile
    from semiflex.io import FilamentsFile

    out = {"network": NetworkFile, "lattice": LatticeFile, "filaments": FilamentsFile,
           "creep": CreepTable, "rheology": RheologyTable, "study": StudyTable,
           "checkpoint_scalars": CheckpointScalars}
    out.update({f"task_options.{t.name}": t.Options for t in TASKS.values() if t.options})
    return out


def results_table() -> str:
    """Markdown: each task's declared result metrics with their JSON types."""
    import json

    from semiflex.schema import json_schema
    from semiflex.study_tasks import TASKS

    lines = ["| task | metrics every run returns (JSON type) |", "|---|---|"]
    for t in TASKS.values():
        props = json.loads(json_schema(t.Result, t.name)).get("properties", {})
        cells = []
        for name, p in props.items():
            typ = p.get("type") or "/".join(x.get("type", "?") for x in p.get("anyOf", [])) or "?"
            if typ == "array":
                typ = f"array of {p.get('items', {}).get('type', '?')}"
            cells.append(f"`{name}` {typ}")
        lines.append(f"| `{t.name}` | {', '.join(cells)} |")
    return "\n".join(lines) + "\n"


def rendered(text: str) -> str:
    from semiflex.schema import json_schema

    known = tables()
    stale = sorted(set(re.findall(r"<!-- schema:([\w.]+) -->", text)) - set(known))
    if stale:  # a table that no longer exists (a removed task) must not keep its schema in the docs
        raise SystemExit(f"{FORMATS}: schema blocks of tables that no longer exist: {', '.join(stale)}")
    for name, model in known.items():
        pat = re.compile(rf"(<!-- schema:{re.escape(name)} -->\n).*?(<!-- /schema:{re.escape(name)} -->)", re.S)
        if not pat.search(text):
            raise SystemExit(f"{FORMATS}: no <!-- schema:{name} --> … <!-- /schema:{name} --> block")
        block = "```json\n" + json_schema(model, name, TITLES.get(name)) + "\n```\n"
        text = pat.sub(lambda m: m.group(1) + block + m.group(2), text)
    pat = re.compile(r"(<!-- results:tasks -->\n).*?(<!-- /results:tasks -->)", re.S)
    if not pat.search(text):
        raise SystemExit(f"{FORMATS}: no <!-- results:tasks --> … <!-- /results:tasks --> block")
    table = results_table()
    return pat.sub(lambda m: m.group(1) + table + m.group(2), text)


def main(argv) -> int:
    old = FORMATS.read_text(encoding="utf-8")
    new = rendered(old)
    if "--check" in argv:
        return 0 if new == old else 1
    FORMATS.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
