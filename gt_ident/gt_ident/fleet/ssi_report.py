"""Figure of a ``gt-fleet ssi`` group: which pieces of which file the segment search used, and why not
the others (matplotlib, no ROS).

``DIR/ssi-<group>-segments.png``: one row per archive file, each gap-free piece a bar over its sample
indices -- green when used for the model, grey when left out (too short for Sontag's bound, no input
excitation, not needed / adding no new direction to Ū or W̄ (4.41)-(4.42)), with the rank of its input
Hankel matrix written on the longer bars.
"""
from __future__ import annotations

from pathlib import Path

from gt_ident.fleet.store import write_atomic

_KIND = (("too short", "0.85"), ("no input excitation", "0.6"), ("", "0.45"))


def _color(c: dict) -> str:
    if c["used"]:
        return "tab:green"
    return next(col for key, col in _KIND if key in c["reason"])


def plot_candidates(doc: dict, path: str | Path) -> Path:
    """Write the figure of one group's JSON document (``ssi-<group>.json``) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    cands = doc.get("candidates", [])
    files = list(dict.fromkeys(c["path"] for c in cands))
    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.35 * max(len(files), 1)))
    span = max((c["k_start"] + c["length"] for c in cands), default=1) - min((c["k_start"] for c in cands), default=0)
    for c in cands:
        y = files.index(c["path"])
        ax.barh(y, c["length"], left=c["k_start"], height=0.6, color=_color(c), edgecolor="none")
        if c["length"] > 0.04 * span:
            ax.text(c["k_start"] + c["length"] / 2, y, f"rank U {c['rank_u']}", ha="center", va="center", fontsize=6)
    ax.set_yticks(range(len(files)), [Path(f).name for f in files], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("sample index k")
    used = sum(c["used"] for c in cands)
    state = "identified" if doc.get("identified") else "NOT identified"
    ax.set_title(f"{doc.get('group', '')}: segment search (4.41)-(4.42): {used} of {len(cands)} pieces used, {state}",
                 fontsize=9)
    fig.legend(handles=[Patch(color="tab:green", label="used"), Patch(color="0.85", label="too short"),
                        Patch(color="0.6", label="no input excitation"),
                        Patch(color="0.45", label="not needed / no new direction")],
               loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0.0, 0.5 / fig.get_figheight(), 1.0, 1.0))
    out = Path(path)
    write_atomic(out, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return out
