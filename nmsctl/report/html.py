"""Self-contained HTML pages: inline CSS, inline PNG figures, a few lines of script, no network.

Every number of the metrics table carries its full-precision value in ``data-value`` (the text
shows it rounded), so a test can check the page against ``metrics.json``.
"""
from __future__ import annotations

import html
import json
import math

from nmsctl._version import __version__

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:0;color:#1b1b1b;background:#fafafa}
header{background:#23395b;color:#fff;padding:14px 24px}header h1{margin:0;font-size:20px}header p{margin:4px 0 0;font-size:13px;opacity:.85}
nav{position:sticky;top:0;background:#fff;border-bottom:1px solid #ddd;padding:6px 24px;font-size:13px;z-index:2}
nav a{margin-right:14px;color:#23395b;text-decoration:none}main{padding:8px 24px 40px;max-width:1400px}
section{background:#fff;border:1px solid #e3e3e3;border-radius:6px;margin:16px 0;padding:10px 16px}
h2{font-size:17px;margin:6px 0 8px}h3{font-size:14px;margin:12px 0 4px}
figure{margin:8px 0}figure img{max-width:100%;height:auto;border:1px solid #eee}figcaption{font-size:12px;color:#555}
table{border-collapse:collapse;font-size:13px;margin:6px 0}th,td{border:1px solid #ddd;padding:3px 8px;text-align:right}
th{background:#f0f3f7}td.l,th.l{text-align:left}tr.bound td{background:#fff3cd}
.warn{background:#fff3cd;border-left:4px solid #e0a800;padding:4px 10px;margin:4px 0;font-size:13px}
.note{font-size:12px;color:#555}code{font-size:12px}
.pair{display:flex;flex-wrap:wrap;gap:16px}.pair>figure{flex:1 1 560px}
"""

# Switches the time-view window; kept tiny and dependency-free
SCRIPT = """
function nmsShowWindow(sel){var id=sel.getAttribute('data-target');var imgs=document.querySelectorAll('[data-window-of="'+id+'"]');
for(var i=0;i<imgs.length;i++){imgs[i].style.display=(String(i)===sel.value)?'block':'none';}}
document.addEventListener('DOMContentLoaded',function(){var s=document.querySelectorAll('select[data-target]');
for(var i=0;i<s.length;i++){nmsShowWindow(s[i]);s[i].addEventListener('change',function(e){nmsShowWindow(e.target);});}});
window.addEventListener('load',function(){var imgs=document.images,bad=0;
for(var j=0;j<imgs.length;j++){if(!imgs[j].complete||imgs[j].naturalWidth===0){bad++;}}
document.body.setAttribute('data-images',String(imgs.length));
document.body.setAttribute('data-broken-images',String(bad));document.body.setAttribute('data-ready','1');});
"""

esc = html.escape


def fmt(v, digits=3) -> str:
    """A number for a table cell (``—`` for None, NaN and inf)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, (int,)) and not isinstance(v, bool):
        return str(v)
    return f"{v:.{digits}f}"


def num_cell(v, key: str, digits=3) -> str:
    """A table cell showing ``v`` rounded, with its full value in ``data-value``."""
    full = "nan" if v is None or (isinstance(v, float) and not math.isfinite(v)) else repr(float(v))
    return f'<td data-key="{esc(key)}" data-value="{full}">{fmt(v, digits)}</td>'


def figure(uri: str, fig_id: str, caption: str, *, extra_attrs: str = "", alt: str | None = None) -> str:
    """An inline figure with its caption (``data-fig`` names it for the browser test)."""
    return (f'<figure data-fig="{esc(fig_id)}"{extra_attrs}><img src="{uri}" alt="{esc(alt or caption)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def window_figures(uris, windows, fig_id: str, caption: str) -> str:
    """Time-view figures of several windows with a selector (only one shown at a time)."""
    opts = "".join(f'<option value="{i}">{a:.1f}–{b:.1f} s</option>' for i, (a, b) in enumerate(windows))
    hidden = ' style="display:none"'
    imgs = "".join(f'<img src="{u}" alt="{esc(caption)} {a:.1f}-{b:.1f} s" data-window-of="{esc(fig_id)}"'
                   f'{"" if i == 0 else hidden}>' for i, (u, (a, b)) in enumerate(zip(uris, windows)))
    sel = (f'<label class="note">window <select data-target="{esc(fig_id)}">{opts}</select></label>'
           if len(windows) > 1 else "")
    return f'<figure data-fig="{esc(fig_id)}">{sel}{imgs}<figcaption>{esc(caption)}</figcaption></figure>'


def page(title: str, subtitle: str, sections: list[tuple[str, str, str]]) -> str:
    """A whole page; ``sections`` = (anchor, heading, inner html)."""
    nav = "".join(f'<a href="#{a}">{esc(h)}</a>' for a, h, _ in sections)
    body = "".join(f'<section id="{a}"><h2>{esc(h)}</h2>{inner}</section>' for a, h, inner in sections)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width,initial-scale=1">'
            f'<meta name="generator" content="nmsctl {esc(__version__)}"><title>{esc(title)}</title>'
            f"<style>{CSS}</style><script>{SCRIPT}</script></head><body>"
            f"<header><h1>{esc(title)}</h1><p>{esc(subtitle)}</p></header><nav>{nav}</nav><main>{body}</main>"
            "</body></html>\n")


def provenance_table(prov: dict) -> str:
    """The provenance record as a two-column table."""
    rows = []
    for k, v in prov.items():
        if k.startswith("input:"):
            rows.append(f'<tr><td class="l">input <code>{esc(k[6:])}</code></td><td class="l"><code>SHA-256 {esc(str(v))}</code></td></tr>')
        else:
            rows.append(f'<tr><td class="l">{esc(k)}</td><td class="l"><code>{esc(str(v))}</code></td></tr>')
    return f"<table>{''.join(rows)}</table>"


def json_block(obj) -> str:
    """``obj`` as indented JSON in a pre block."""
    return f"<pre class=\"note\">{esc(json.dumps(obj, indent=1, default=str))}</pre>"
