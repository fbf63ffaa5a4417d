"""Rewrites job records written before ibc-inv's default phase 3 changed.

ibc-inv's default phase 3 was the paper's (the encoder on every
observation dim, BC+IRMv1 on the NF-iVAE's means); it is now the encoder
on the dims of ICP's search with plain BC on the encoder's outputs, the
configuration the panel plan measured as
``ibc-inv+invariant-encoder+bc-on-encoder``. The same computations keep
their outcomes under new names and bytes:

- an ibc-inv configuration always writes ``encoder_inputs`` and
  ``policy_trained_on`` (a field left out now means ibc-inv's default, not
  IBC's): the old files, which left out ``{"rule": "all"}`` and
  ``"latents"``, get them written in;
- labels: ``ibc-inv[/...]`` (the paper's phase 3) becomes
  ``ibc-inv+paper-phase-3[/...]``, and
  ``ibc-inv+invariant-encoder+bc-on-encoder[/...]`` becomes
  ``ibc-inv[/...]``; the other variants keep their names.

Each changed record is written under its new hash (the FNV-1a 64 of the
job's canonical JSON, as ``agent/src/experiments/hash.rs`` computes it,
numbers kept as the file wrote them) and the old file removed. Before
anything is written, every record's stored hash is recomputed from its
file and must match, so the hashing here is checked on the records
themselves. Idempotent: a record already in the new form is left alone,
and an old one whose new form is already there is removed.
``cargo test -p ibc-agent --test records`` then checks every record
against the build's plan.

    python3 scripts/migrate_ibc_inv_records.py docs/panel-full/jobs docs/panel-full/diagnostics/jobs
"""

from __future__ import annotations

import json
import os
import sys

FNV_OFFSET = 0xCBF29CE484222325
FNV_PRIME = 0x100000001B3

RENAMED = {
    "ibc-inv": "ibc-inv+paper-phase-3",
    "ibc-inv+invariant-encoder+bc-on-encoder": "ibc-inv",
}


class Number(str):
    """A JSON number kept as the text the file holds."""


def parse(text: str):
    return json.loads(text, parse_float=Number, parse_int=Number)


def fnv1a64(data: bytes) -> int:
    h = FNV_OFFSET
    for b in data:
        h = ((h ^ b) * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return h


def canonical(value) -> str:
    if isinstance(value, dict):
        keys = sorted(value, key=lambda k: k.encode())
        return "{" + ",".join(json.dumps(k, ensure_ascii=False) + ":" + canonical(value[k]) for k in keys) + "}"
    if isinstance(value, list):
        return "[" + ",".join(canonical(v) for v in value) + "]"
    if isinstance(value, Number):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    raise TypeError(f"not JSON: {value!r}")


def pretty(value, indent: str = "") -> str:
    inner = indent + "  "
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{inner}{json.dumps(k, ensure_ascii=False)}: {pretty(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(value, list):
        if not value:
            return "[]"
        return "[\n" + ",\n".join(inner + pretty(v, inner) for v in value) + "\n" + indent + "]"
    return canonical(value)


def job_hash(job: dict) -> str:
    return f"{fnv1a64(canonical(job).encode()):016x}"


def migrate_job(job: dict) -> bool:
    """Rewrites `job` in place; whether anything changed."""
    policy = job.get("policy", {})
    config = policy.get("config") if policy.get("kind") == "learner" else None
    if not config or config.get("method") != "ibc-inv":
        return False
    changed = False
    fields = config["config"]
    for key, paper in (("encoder_inputs", {"rule": "all"}), ("policy_trained_on", "latents")):
        if key not in fields:
            fields[key] = paper
            changed = True
    if changed or "+bc-on-encoder" in job["label"]:
        base, sep, rest = job["label"].partition("/")
        if base in RENAMED:
            job["label"] = RENAMED[base] + sep + rest
            changed = True
    return changed


def main(folders: list[str]) -> None:
    records = []
    for folder in folders:
        for name in sorted(os.listdir(folder)):
            if not name.endswith(".json"):
                continue
            path = os.path.join(folder, name)
            with open(path) as f:
                record = parse(f.read())
            stored = name[: -len(".json")]
            if record["hash"] != stored or job_hash(record["job"]) != stored:
                sys.exit(f"{path}: its hash does not recompute here; nothing was written")
            records.append((folder, path, record))
    moved = 0
    for folder, path, record in records:
        if not migrate_job(record["job"]):
            continue
        new = job_hash(record["job"])
        record["hash"] = new
        target = os.path.join(folder, new + ".json")
        if os.path.exists(target):
            # Copied in again after a migration: the same run, already here.
            with open(target) as f:
                there = parse(f.read())
            if there["job"] != record["job"] or there["outcome"] != record["outcome"]:
                sys.exit(f"{path}: its new name {target} holds another record")
            os.remove(path)
            moved += 1
            continue
        tmp = target + ".tmp"
        with open(tmp, "w") as f:
            f.write(pretty(record) + "\n")
        os.replace(tmp, target)
        os.remove(path)
        moved += 1
    print(f"{len(records)} records checked, {moved} rewritten")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
