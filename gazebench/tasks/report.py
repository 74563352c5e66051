"""`gazebench report DIR`: a table of every finished run under DIR, their learning curves, and
`report.html`. For an ablate dir the page also has each study's tables (mean ± std, bootstrap
CIs, IQM, comparisons), bar charts and learning curves, recomputed from its finished runs,
with the exact command, git commit, wall time and machine. The page is one file: its
images are embedded, and it loads nothing from the network.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
import time
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.metrics_log import read_metrics
from gazebench.runtime.validate import value_or_none


def _dir(cfg: DictConfig) -> Path:
    value = value_or_none(cfg, "dir")
    if not value:
        raise ConfigError("dir is required: gazebench report <runs dir | sweep dir>")
    path = Path(str(value)).expanduser()
    if not path.is_dir():
        what = "a file, not a directory" if path.exists() else "no such directory"
        raise ConfigError(f"dir={value}: {what} (a runs, sweep or ablate dir)")
    return path


def finished_runs(root: Path, exclude: Path | None = None) -> list[Path]:
    """Run dirs under `root` that wrote summary.json (a failed or running one has none)."""
    runs = sorted(p.parent for p in root.rglob("summary.json"))
    return [
        r
        for r in runs
        if exclude is None or exclude.resolve() not in (r.resolve(), *r.resolve().parents)
    ]


def _pool(cfg: DictConfig) -> list[Path]:
    """`pool=[DIR, ...]`: more ablate dirs of dir's grid (or a subset of its cells) at other
    seeds, tabled with it."""
    value = cfg.get("pool")
    if value is None:
        return []
    if isinstance(value, str) or not OmegaConf.is_list(value):
        raise ConfigError(
            f"pool={value!r}: must be a list of ablate dirs, e.g. pool=[runs/ablate/X]"
        )
    out = []
    for entry in value:
        path = Path(str(entry)).expanduser()
        if not path.is_dir():
            raise ConfigError(f"pool: {entry}: no such directory")
        out.append(path)
    return out


def validate(cfg: DictConfig) -> None:
    from gazebench.tasks import ablate

    root = _dir(cfg)
    if not finished_runs(root):
        raise ConfigError(f"dir={root}: holds no finished run (no summary.json below it)")
    pool = _pool(cfg)
    if pool:
        ablate.check_pool(root, pool)
    columns = cfg.get("columns")
    if not OmegaConf.is_list(columns) or not all(isinstance(c, str) for c in columns):
        raise ConfigError(
            f"columns={columns!r}: must be a list of metric names, e.g. "
            "columns=[eval/success_rate,train/spl]"
        )
    if not isinstance(cfg.get("curve"), str):
        raise ConfigError(
            f"curve={cfg.get('curve')!r}: must be one metric name, e.g. curve=train/spl"
        )
    compare = cfg.get("compare")
    if compare is not None:
        if not OmegaConf.is_list(compare):
            raise ConfigError(
                f"compare={compare!r}: must be a list of {{factor, a, b[, metric][, by, by_a, "
                "by_b]}, or null for the preset's own"
            )
        if not ablate.is_ablate_dir(root):
            raise ConfigError(f"compare: dir={root} is not an ablate dir; only ablations compare")
        main = OmegaConf.load(root / ".hydra" / "config.yaml").ablation
        ablate.validate_compare("compare", ablate.with_compare(main, compare))


def run(cfg: DictConfig) -> dict[str, Any]:
    from gazebench.tasks import ablate

    root = _dir(cfg)
    pool = _pool(cfg)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [r for d in [root, *pool] for r in finished_runs(d, exclude=out)]
    columns = list(cfg.columns)
    rows = []
    for r in runs:
        summary = json.loads((r / "summary.json").read_text())
        overrides_file = r / ".hydra" / "overrides.yaml"
        overrides = list(OmegaConf.load(overrides_file)) if overrides_file.exists() else []
        metrics = summary.get("metrics") or {}
        rows.append(
            {
                "run": _relative(r, root, pool),
                "command": summary.get("command"),
                "seed": summary.get("seed"),
                "overrides": " ".join(str(o) for o in overrides),
                **{
                    c: metrics.get(c, math.nan)
                    if isinstance(metrics.get(c, math.nan), int | float)
                    else math.nan
                    for c in columns
                },
            }
        )
    shown = [
        c for c in columns if any(isinstance(r[c], float) and math.isfinite(r[c]) for r in rows)
    ]
    with (out / "report.csv").open("w", newline="") as f:
        w = csv.DictWriter(
            f, fieldnames=["run", "command", "seed", "overrides", *shown], extrasaction="ignore"
        )
        w.writeheader()
        w.writerows(rows)
    header = ["run", "command", "seed", "overrides", *shown]
    lines = [
        f"# report of {root}",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r[h]) for h in header) + " |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _print(rows, header, title=f"{len(rows)} finished runs under {root}")
    curves = _plot_curves(out / "report.png", [r["run"] for r in rows], runs, str(cfg.curve))
    studies = (
        ablate.summarise_dir(root, out, pool=pool, compare=cfg.get("compare"))
        if ablate.is_ablate_dir(root)
        else []
    )
    page = write_html(out / "report.html", root, rows, header, studies, out, curves > 0, pool)
    write_summary(
        cfg,
        {"runs": len(rows), "curves": curves, "studies": len(studies)},
        dir=str(root),
        html=str(page),
        pooled=[{"dir": str(d), **_provenance(d)} for d in pool],
    )
    print(f"report: {page}")
    return {"runs": len(rows), "curves": curves, "studies": len(studies), "html": str(page)}


def _relative(run: Path, root: Path, pool: list[Path]) -> str:
    """A run's name in the table: relative to dir, or to its pooled dir (named with it)."""
    for base in [root, *pool]:
        if base == run or base in run.parents:
            rel = "." if run == base else str(run.relative_to(base))
            return rel if base == root else f"{base.name}/{rel}"
    return str(run)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.3f}"
    return "" if v is None else str(v)


def _print(rows: list[dict], header: list[str], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for h in header:
        table.add_column(h, overflow="fold")
    for r in rows:
        table.add_row(*(_cell(r[h]) for h in header))
    Console(width=max(120, 18 * len(header))).print(table)


def _plot_curves(path: Path, names: list[str], runs: list[Path], key: str) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    n = 0
    for name, r in zip(names, runs, strict=True):
        if not (r / "metrics.jsonl").exists():
            continue
        points = [
            (m["step"], m[key]) for m in read_metrics(r / "metrics.jsonl") if m.get(key) is not None
        ]
        if points:
            xs, ys = zip(*points, strict=True)
            ax.plot(xs, ys, label=name)
            n += 1
    ax.set_xlabel("step (frames or epochs)")
    ax.set_ylabel(key)
    if n and n <= 12:
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return n


# -- report.html -------------------------------------------------------------------------------
_CSS = """
body { font-family: sans-serif; margin: 2em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f0f0; }
td.f, th.f { text-align: left; }
dl { display: grid; grid-template-columns: max-content auto; gap: 2px 1em; }
dt { font-weight: bold; }
code { background: #f4f4f4; padding: 1px 4px; word-break: break-all; }
img { max-width: 100%; border: 1px solid #ddd; margin: 4px 0; }
.note { color: #555; font-size: 13px; }
.figs { display: flex; flex-wrap: wrap; gap: 8px; align-items: flex-start; }
"""


def _esc(v: Any) -> str:
    return html.escape(_cell(v) if not isinstance(v, str) else v)


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _provenance(root: Path) -> dict[str, Any]:
    """What the ablate dir records of its runs: summary.json once finished, else ablate.json."""
    from gazebench.tasks.ablate import START_FILE, command_line

    summary_file, start_file = root / "summary.json", root / START_FILE
    summary = json.loads(summary_file.read_text()) if summary_file.is_file() else {}
    start = json.loads(start_file.read_text()) if start_file.is_file() else {}
    sessions = summary.get("sessions") or start.get("sessions") or []
    first = sessions[0] if sessions else {}
    estimate = first.get("estimate") or {}
    return {
        "command": summary.get("command_line")
        or start.get("command_line")
        or (command_line(summary["argv"]) if summary.get("argv") else None),
        "git_commit": summary.get("git_commit") or start.get("git_commit"),
        "machine": summary.get("machine") or start.get("machine"),
        "wall_s": summary.get("wall_s"),
        "estimated_wall_s": summary.get("estimated_wall_s", estimate.get("wall_s")),
        "finished": summary_file.is_file(),
        "sessions": len(sessions),
    }


def _machine_text(m: dict | None) -> str:
    if not m:
        return "n/a"
    from gazebench.runtime.machine import machine_line

    return machine_line(m)


def _study_html(name: str, result: dict[str, Any], out_dir: Path) -> list[str]:
    from gazebench.tasks.ablate import comparison_line, table_cells, table_header

    factors, metrics = result["factors"], result["metrics"]
    header = table_header(factors, metrics)
    parts = [f"<h2>{html.escape(result['title'])}</h2>", "<table>", "<tr>"]
    parts += [f'<th class="{"f" if h in factors else ""}">{html.escape(h)}</th>' for h in header]
    parts.append("</tr>")
    for t in result["table"]:
        cells = table_cells(t, factors, metrics)
        parts.append(
            "<tr>"
            + "".join(
                f'<td class="{"f" if i < len(factors) else ""}">{html.escape(c)}</td>'
                for i, c in enumerate(cells)
            )
            + "</tr>"
        )
    parts.append("</table>")
    parts.append(
        '<p class="note">95% CIs: percentile stratified bootstrap over seeds (rliable, '
        "Agarwal et al. 2021); IQM over seeds × eval episodes.</p>"
    )
    if result["tests"]:
        parts.append("<ul>")
        parts += [f"<li>{html.escape(comparison_line(t))}</li>" for t in result["tests"]]
        parts.append("</ul>")
    files = result["files"]
    parts.append('<div class="figs">')
    parts.append(_img(out_dir / files["bars"], f"{name}: bar chart with CIs"))
    for curve in files["curves"]:
        parts.append(_img(out_dir / curve, f"{name}: learning curve {curve}"))
    parts.append("</div>")
    return parts


def write_html(
    path: Path,
    root: Path,
    rows: list[dict],
    header: list[str],
    studies: list[tuple[str, dict[str, Any]]],
    out_dir: Path,
    has_curves: bool,
    pool: list[Path] = (),
) -> Path:
    from gazebench.runtime.machine import machine_info
    from gazebench.runtime.provenance import git_commit

    provs = [(d, _provenance(d)) for d in [root, *pool]] if studies else []
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>gazebench report: {html.escape(root.name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>gazebench report: {html.escape(str(root))}</h1>",
        "<dl>",
    ]

    def item(key: str, value: str) -> None:
        parts.append(f"<dt>{html.escape(key)}</dt><dd>{value}</dd>")

    from gazebench.tasks.ablate import hms

    for d, prov in provs:
        wall = prov["wall_s"]
        est = prov["estimated_wall_s"]
        if pool:
            item("ablate dir", f"<code>{html.escape(str(d))}</code>")
        item("command", f"<code>{html.escape(prov['command'] or 'n/a')}</code>")
        item("git commit", f"<code>{html.escape(prov['git_commit'] or 'n/a')}</code>")
        item(
            "wall time",
            html.escape(
                (hms(wall) if wall is not None else "not finished")
                + (f" (estimated {hms(est)})" if est is not None else "")
                + (f", {prov['sessions']} sessions" if prov["sessions"] > 1 else "")
            ),
        )
        item("machine", html.escape(_machine_text(prov["machine"])))
    item("report made", html.escape(time.strftime("%Y-%m-%d %H:%M:%S")))
    item("report machine", html.escape(_machine_text(machine_info())))
    item("report code", f"<code>{html.escape(git_commit() or 'n/a')}</code>")
    parts.append("</dl>")
    for name, result in studies:
        parts += _study_html(name, result, out_dir)
    parts.append(f"<h2>All finished runs ({len(rows)})</h2><table><tr>")
    parts += [f'<th class="f">{html.escape(h)}</th>' for h in header]
    parts.append("</tr>")
    for r in rows:
        parts.append("<tr>" + "".join(f'<td class="f">{_esc(r[h])}</td>' for h in header) + "</tr>")
    parts.append("</table>")
    if has_curves:
        parts.append(_img(out_dir / "report.png", "learning curves of every run"))
    parts.append("</body></html>")
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path
