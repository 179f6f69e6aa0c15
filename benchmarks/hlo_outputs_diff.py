"""Issue 17: the metrics' per-robot outputs as arrays change only the program's outputs.

    python benchmarks/hlo_outputs_diff.py dump DIR          # the four programs' StableHLO
    python benchmarks/hlo_outputs_diff.py diff OLD_DIR NEW_DIR

`dump` writes the lowered StableHLO of `evaluate_fn` (batch 64, fig9a, 6.4 s; the default
Config and Config.reference(), CPU and GPU plans, the camera kernel replaced by "xla" as in
benchmarks/hlo_default.py) with locations stripped. `diff` drops from OLD's main function
the slice + reshape pairs whose result is only a program output (the per-robot columns
robot_tasks_<i>, robot_tasks_<i>_<colour> that metrics.run_metrics used to build one by
one), numbers SSA values and functions in order of appearance (per function), and prints
the lines that still differ: for a change of outputs only, just the main signature and its
return.
"""
from __future__ import annotations

import os
import re
import sys


def dump(out_dir: str) -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np
    import mjxswarm as mx
    from mjxswarm import execution, presets
    from mjxswarm.sim import evaluate_fn
    os.makedirs(out_dir, exist_ok=True)
    for name, cfg in (("default", mx.Config(horizon_s=6.4)), ("reference", mx.Config.reference())):
        for plat in ("cpu", "gpu"):
            plan = execution.plan_for(cfg, 65536 if plat == "gpu" else 64, platform=plat)
            if plan.camera == "kernel":
                plan = plan.replace(camera="xla")
            p = jax.tree_util.tree_map(lambda a: np.repeat(a[None], 64, 0),
                                       presets.get("fig9a").params)
            k = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(64, dtype=jnp.uint32))
            txt = evaluate_fn(cfg, plan).lower(p, k).as_text()
            body = "\n".join(l for l in txt.split("\n") if not l.startswith("#loc"))
            body = re.sub(r"loc\([^()]*(\([^()]*\))*[^()]*\)", "", body)
            with open(os.path.join(out_dir, f"{name}_{plat}.mlir"), "w") as f:
                f.write(body)


def canon(path: str, drop_output_slices: bool) -> list[str]:
    lines = open(path).read().split("\n")
    if drop_output_slices:
        ret = next(i for i, l in enumerate(lines) if l.strip().startswith("return %"))
        skip = set()
        for i, l in enumerate(lines[:ret]):
            m = re.match(r"\s*(%\d+) = stablehlo.reshape (%\d+) : \(tensor<\d+x1(x1)?xi32>\)"
                         r" -> tensor<\d+xi32>", l)
            if not m or not re.search(re.escape(m.group(2)) + r" = stablehlo.slice", lines[i - 1]):
                continue
            uses = [j for j, k in enumerate(lines[:ret + 1])
                    if j != i and re.search(re.escape(m.group(1)) + r"\b", k)]
            if uses == [ret]:
                skip |= {i - 1, i}
        lines = [l for i, l in enumerate(lines) if i not in skip]
        print(f"  dropped {len(skip) // 2} output slice + reshape pairs")
    values, funcs, out = {}, {}, []
    for l in lines:
        if "func.func" in l:
            values.clear()
        l = re.sub(r"%\d+", lambda m: values.setdefault(m.group(0), f"%v{len(values)}"), l)
        l = re.sub(r"@[A-Za-z_]\w*", lambda m: funcs.setdefault(m.group(0), f"@f{len(funcs)}"), l)
        out.append(l)
    return out


def diff(old_dir: str, new_dir: str) -> None:
    for f in sorted(os.listdir(new_dir)):
        print(f)
        a, b = canon(os.path.join(old_dir, f), True), canon(os.path.join(new_dir, f), False)
        d = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
        print(f"  lines {len(a)} / {len(b)}; differing: {len(d)}:",
              [b[i].strip()[:60] + " ..." for i in d])


if __name__ == "__main__":
    {"dump": lambda: dump(sys.argv[2]), "diff": lambda: diff(sys.argv[2], sys.argv[3])}[sys.argv[1]]()
