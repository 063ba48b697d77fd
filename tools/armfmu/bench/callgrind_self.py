"""Self cost (Ir) per function of a callgrind output file (uncompressed names).

Usage: python callgrind_self.py FILE [--steps N] [--top K] [--json]
       python callgrind_self.py --parts BASE --steps N [--top K] --out FILE.json
Prints the total and the K most expensive functions by self cost (instructions executed
in the function itself, inlined code included), per step if --steps is given. With
--parts, reads every BASE.<i> dumped by `fmu_bench --callgrind` (one part per FMU, named by
its trigger "Client Request: <model>") and writes {model: {ir, ir_per_step, top}} as JSON.
"""
import collections
import json
import re
import sys
from pathlib import Path


def self_costs(path):
    costs = collections.Counter()
    obj = fn = None
    after_call = False
    total = None
    with open(path) as f:
        for line in f:
            line = line.rstrip("\n")
            if line.startswith("summary:") or line.startswith("totals:"):
                total = int(line.split()[1])
            elif line.startswith("ob="):
                obj = line[3:]
            elif line.startswith("fn="):
                fn = line[3:]
                after_call = False
            elif line.startswith("calls="):
                after_call = True
            elif line and (line[0].isdigit() or line[0] in "+-*" or line.startswith("0x")):
                if after_call:  # inclusive cost of the call just named
                    after_call = False
                    continue
                parts = line.split()
                if len(parts) >= 2 and fn is not None:
                    try:
                        costs[(fn, obj)] += int(parts[-1])
                    except ValueError:
                        pass
    return total, costs


def short_obj(o):
    o = o or "?"
    return re.sub(r".*/", "", o)


def trigger(path):
    with open(path) as f:
        for line in f:
            if line.startswith("desc: Trigger:"):
                return line.split(":", 2)[2].strip()
            if line.startswith("fn=") or line.startswith("ob="):
                return None
    return None


def parts(base, steps, top):
    out = {}
    i = 1
    while Path(f"{base}.{i}").exists():
        path = f"{base}.{i}"
        t = trigger(path) or ""
        model = t.replace("Client Request:", "").strip() or f"part{i}"
        total, costs = self_costs(path)
        out[model] = {
            "ir": total, "steps": steps, "ir_per_step": total / steps,
            "top": [{"function": fn, "object": short_obj(ob), "ir_per_step": c / steps, "share": c / total}
                    for (fn, ob), c in costs.most_common(top)],
        }
        i += 1
    return out


def main(argv):
    if "--parts" in argv:
        base = argv[argv.index("--parts") + 1]
        steps = int(argv[argv.index("--steps") + 1])
        top = int(argv[argv.index("--top") + 1]) if "--top" in argv else 12
        res = parts(base, steps, top)
        Path(argv[argv.index("--out") + 1]).write_text(json.dumps(res, indent=1) + "\n")
        for m, r in res.items():
            print(f"  {m:15s} {r['ir_per_step']:8.1f} instructions/step", file=sys.stderr)
        return
    path = argv[1]
    steps = None
    top = 15
    as_json = "--json" in argv
    if "--steps" in argv:
        steps = int(argv[argv.index("--steps") + 1])
    if "--top" in argv:
        top = int(argv[argv.index("--top") + 1])
    total, costs = self_costs(path)
    rows = [(c, fn, short_obj(ob)) for (fn, ob), c in costs.most_common(top)]
    if as_json:
        print(json.dumps({"total": total, "steps": steps, "functions": [
            {"function": fn, "object": ob, "ir": c, "ir_per_step": c / steps if steps else None,
             "share": c / total if total else None} for c, fn, ob in rows]}, indent=1))
        return
    print(f"total Ir {total:,}" + (f" = {total / steps:.1f} per step" if steps else ""))
    for c, fn, ob in rows:
        per = f"{c / steps:8.1f}/step " if steps else ""
        print(f"{c:>14,} {100 * c / total:5.1f}% {per} {fn}  [{ob}]")


if __name__ == "__main__":
    main(sys.argv)
