"""A static HTML report of an output folder: `report.html`, readable offline.

`write(DIR)` reads a sweep or tuning folder (`mjxswarm.results.load`) and writes
DIR/report.html: what was run (name, description, command line, revision, device), the
summary table (mean ± SD [95 % t-interval] per setting), the paper's claims where the sweep
file states them (and a claims.json beside the outputs, when there is one), every figure of
the folder, one episode as an animated GIF, and the manifest. Images are embedded as
data: URIs and the style sheet is inline: the file needs no network and no other file.
The sweep and PSO command lines write it after their outputs (`--no-gif` skips the
episode); `python -m mjxswarm.report DIR` writes it again for a finished folder.
"""
from __future__ import annotations

import argparse
import base64
import html
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from . import io as mio
from .metrics import PAPER_METRICS

__all__ = ["write", "render_html", "episode", "main"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1150px;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;margin-top:1.8em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right}th{background:#f2f2f2}
td.l,th.l{text-align:left}.meta td{text-align:left}.na{color:#999}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}pre{background:#f7f7f7;padding:.8em;overflow:auto;font-size:.8em}
blockquote{margin:.4em 0 .4em 1em;padding-left:.8em;border-left:3px solid #bbb;color:#333}
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _data_uri(path: Path) -> str:
    mime = {".png": "image/png", ".gif": "image/gif", ".svg": "image/svg+xml"}[path.suffix.lower()]
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _num(v: Any, digits: int = 3) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return _e(v)
    return "<span class=na>n/a</span>" if not math.isfinite(f) else f"{f:.{digits}f}"


def _summary_table(summary: pd.DataFrame, metrics: Sequence[str]) -> str:
    cols = list(summary.columns)
    front = [c for c in cols[: cols.index("runs")] if c != "setting"] if "runs" in cols else ["label"]
    head = "".join(f"<th class=l>{_e(c)}</th>" for c in front) + "<th>runs</th>" + "".join(
        f"<th>{_e(m)}<br><small>mean ± SD [95 % t-interval]</small></th>" for m in metrics)
    body = []
    for _, r in summary.iterrows():
        cells = "".join(f"<td class=l>{_e(_fmt_key(r[c]))}</td>" for c in front)
        cells += f"<td>{int(r['runs'])}</td>"
        for m in metrics:
            cells += (f"<td>{_num(r[f'{m}_mean'])} ± {_num(r[f'{m}_std'])} "
                      f"[{_num(r[f'{m}_ci_low'])}, {_num(r[f'{m}_ci_high'])}]</td>")
        body.append(f"<tr>{cells}</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _fmt_key(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "∞" if math.isinf(v) and v > 0 else f"{v:g}"
    return str(v)


def _claims(res: Any) -> list[str]:
    """The sweep file's claims (the paper's statements about its figure)."""
    text = (res.manifest.get("input") or {}).get("text")
    if res.kind != "sweep" or not text:
        return []
    try:
        from .sweep import schema as sweep
        return list(sweep.loads(text).claims)
    except Exception:   # a file this version cannot read: the report goes on without
        return []


def _claims_json(folder: Path) -> str:
    p = folder / "claims.json"
    if not p.is_file():
        return ""
    try:
        data = json.loads(p.read_text())
    except ValueError:
        return ""
    items = data if isinstance(data, list) else data.get("claims", [data])
    out = []
    for it in items:
        if isinstance(it, dict):
            out.append("<li>" + "; ".join(f"<b>{_e(k)}</b>: {_e(v)}" for k, v in it.items()) + "</li>")
        else:
            out.append(f"<li>{_e(it)}</li>")
    return f"<h3>claims.json</h3><ul>{''.join(out)}</ul>"


def _pso_section(best: dict) -> str:
    c, p = best["chosen"], best["paper_best"]
    d = best["chosen_minus_paper_best"]["score"]
    ci = ("n/a (too few paired runs)" if not (math.isfinite(d["ci_low"]) and math.isfinite(d["ci_high"]))
          else f"[{d['ci_low']:+.4f}, {d['ci_high']:+.4f}]")
    searched = ", ".join(f"{_e(k)} = {v:.4g}" for k, v in c["searched"].items())
    return (f"<h2>Chosen setting</h2><p><b>{_e(c['label'])}</b>: {searched}.<br>Score "
            f"{c['score']['mean']:.4f} against the paper's best {_e(p['label'])} "
            f"{p['score']['mean']:.4f} on the same {c['runs']} run keys: paired difference "
            f"{d['mean']:+.4f}, 95 % t-interval {ci}.</p>")


def render_html(folder: str | Path, gif: Path | None = None) -> str:
    """The report of an output folder as one HTML string (everything embedded)."""
    from . import results
    folder = Path(folder)
    res = results.load(folder)
    man = res.manifest
    inp = man.get("input") or {}
    metrics = [m for m in (*PAPER_METRICS, "score") if m in res.metrics]
    title = inp.get("name") or folder.name
    desc = ""
    if res.kind == "sweep" and inp.get("text"):
        try:
            from .sweep import schema as sweep
            desc = sweep.loads(inp["text"]).description
        except Exception:
            desc = ""
    rev = man.get("git_revision") or "unknown"
    cmd = (man.get("command") or {}).get("line", "")
    meta_rows = [("kind", res.kind), ("created (UTC)", man.get("created_utc", "")),
                 ("command", cmd), ("git revision", rev),
                 ("package version", man.get("version", "")),
                 ("device", f"{man.get('device_kind', '')} ({', '.join(man.get('devices', []))})"),
                 ("runs per setting", inp.get("runs", "")), ("seed", inp.get("seed", "")),
                 ("Config (non-default)", ", ".join(f"{k} = {v}" for k, v in
                                                    (inp.get("config_changed") or {}).items())
                  or "defaults"),
                 ("intervals", (man.get("statistics") or {}).get("interval", ""))]
    parts = [f"<!doctype html><html lang=en><head><meta charset=utf-8>"
             f"<meta name=viewport content='width=device-width,initial-scale=1'>"
             f"<title>{_e(title)}: mjxswarm report</title><style>{_CSS}</style></head><body>",
             f"<h1>{_e(title)}</h1>", f"<p>{_e(desc)}</p>" if desc else "",
             "<table class=meta>" + "".join(f"<tr><th class=l>{_e(k)}</th><td>{_e(v)}</td></tr>"
                                            for k, v in meta_rows) + "</table>"]
    if res.kind == "pso" and res.best:
        parts.append(_pso_section(res.best))
    parts.append("<h2>Summary</h2>" + _summary_table(res.summary, metrics))
    claims = _claims(res)
    if claims or (folder / "claims.json").is_file():
        parts.append("<h2>The paper's claims</h2>"
                     + "".join(f"<blockquote>{_e(c)}</blockquote>" for c in claims)
                     + _claims_json(folder))
    figs = [p for p in sorted(folder.glob("*.png"))]
    if figs:
        parts.append("<h2>Figures</h2>")
        for p in figs:
            parts.append(f"<figure><img alt='{_e(p.name)}' src='{_data_uri(p)}'>"
                         f"<figcaption>{_e(p.name)}</figcaption></figure>")
    if gif is not None and Path(gif).is_file():
        parts.append("<h2>One episode</h2><figure>"
                     f"<img alt='episode' src='{_data_uri(Path(gif))}'>"
                     f"<figcaption>{_e(Path(gif).name)}: {_e(_gif_caption(res))}</figcaption>"
                     "</figure>")
    parts.append("<h2>Manifest</h2><details><summary>manifest.json</summary><pre>"
                 + _e(json.dumps(man, indent=2, default=str)) + "</pre></details>")
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)


def _episode_setting(res: Any) -> tuple[str, Any, int]:
    """(label, Params, setting id for the key) of the episode to draw: the first setting of
    a sweep, the chosen setting of a tuning run."""
    from . import results
    from .config import PARAM_NAMES, Params
    if res.kind == "pso" and res.best:
        c = res.best["chosen"]
        setting = int(res.best["final_seeds"]["setting"])
        return c["label"], Params(**{k: c["params"][k] for k in PARAM_NAMES}), setting
    row = res.runs.iloc[0]
    return str(row["label"]), results.row_params(row), int(row["setting"])


def _gif_caption(res: Any) -> str:
    label, _, setting = _episode_setting(res)
    seed = int(res.runs["seed"].iloc[0])
    secs = min(30.0, res.config.horizon_s)
    return (f"the first {secs:g} s of setting {label}, run 0 (its key: seed {seed}, setting "
            f"{setting}, run 0), seen from above")


def episode(folder: str | Path, seconds: float = 30.0) -> Path:
    """Draw one episode of the folder's runs as episode.gif (see `_gif_caption`)."""
    from . import render, results
    from .sim import run_key
    folder = Path(folder)
    res = results.load(folder)
    _, params, setting = _episode_setting(res)
    seed = int(res.runs["seed"].iloc[0])
    return render.episode_gif(res.config, params, run_key(seed, setting, 0),
                              folder / "episode.gif", seconds=seconds,
                              size=render.video_size(res.config))


def write(folder: str | Path, gif: bool = True) -> Path:
    """Write folder/report.html (and, with gif, folder/episode.gif first); returns its path."""
    folder = Path(folder)
    g = episode(folder) if gif else (folder / "episode.gif" if (folder / "episode.gif").is_file()
                                     else None)
    return mio.atomic_write_text(folder / "report.html", render_html(folder, g))


@mio.one_line_on_signals("an earlier report.html is left as it was", "rerun it to start over")
def main(argv: Sequence[str] | None = None) -> int:
    """`python -m mjxswarm.report DIR [--no-gif]`."""
    p = argparse.ArgumentParser(prog="python -m mjxswarm.report",
                                description="Write DIR/report.html for a finished sweep or "
                                            "tuning output folder (offline, one file).")
    p.add_argument("folder", metavar="DIR")
    p.add_argument("--no-gif", action="store_true", help="no episode animation")
    mio.one_line_parser_error(p)
    args = p.parse_args(argv)
    try:
        path = write(args.folder, gif=not args.no_gif)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
