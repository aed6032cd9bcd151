"""Pictures of DFAs with matplotlib: a circular layout with guarded edges.

This module owns :func:`plot_dfa`, behind :meth:`~riskltl.logic.automaton.DFA.plot` and
:meth:`~riskltl.logic.automaton.DFA.draw`. matplotlib is imported only when a DFA is drawn.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_dfa"]


def plot_dfa(dfa, ax=None):
    """Draw ``dfa`` (a :class:`~riskltl.logic.automaton.DFA`) with matplotlib; return the Figure.

    States lie on a circle; final states get a double circle, the initial state an incoming
    arrow, and each edge its guard (:meth:`~riskltl.logic.automaton.DFA.edge_guards`). Draws into
    ``ax`` when given, else into a new Figure sized to the number of states.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, FancyArrowPatch

    n = dfa.num_states
    if ax is None:
        size = 2.5 + 1.1 * n ** 0.5 * 2
        fig = Figure(figsize=(size, size))
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    r_node = 0.22
    radius = 0.0 if n == 1 else max(1.0, 0.75 * n / np.pi)
    angles = [np.pi - 2 * np.pi * i / n for i in range(n)]
    pos = [np.array([radius * np.cos(a), radius * np.sin(a)]) for a in angles]
    outward = [np.array([np.cos(a), np.sin(a)]) if n > 1 else np.array([0.0, 1.0]) for a in angles]

    def rot(v: np.ndarray, t: float) -> np.ndarray:
        c, s = np.cos(t), np.sin(t)
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])

    for q in range(n):
        ax.add_patch(Circle(pos[q], r_node, fill=True, facecolor="white", edgecolor="black",
                            lw=1.2, zorder=3))
        if dfa.is_final(q):
            ax.add_patch(Circle(pos[q], r_node * 0.8, fill=False, edgecolor="black", lw=1.0,
                                zorder=4))
        ax.text(*pos[q], str(q), ha="center", va="center", fontsize=10, zorder=5)
    # initial arrow, pointing inwards from outside the layout
    u0 = outward[dfa.initial]
    tip = pos[dfa.initial] + u0 * r_node
    ax.add_patch(FancyArrowPatch(tip + u0 * 0.45, tip, arrowstyle="-|>", mutation_scale=12,
                                 lw=1.2, color="black", shrinkA=0, shrinkB=0))
    ax.text(*(tip + u0 * 0.62), "start", ha="center", va="center", fontsize=7)

    edges = dfa.edge_guards()
    for (q, r), label in edges.items():
        if q == r:
            # the initial arrow comes in along `outward`; turn that state's loop aside
            u = outward[q] if q != dfa.initial else rot(outward[q], -np.pi / 2)
            a = pos[q] + r_node * rot(u, 0.6)
            b = pos[q] + r_node * rot(u, -0.6)
            patch = FancyArrowPatch(a, b, connectionstyle="arc3,rad=-2.2", arrowstyle="-|>",
                                    mutation_scale=10, lw=1.0, color="black", shrinkA=0,
                                    shrinkB=0)
            ax.add_patch(patch)
            lp = pos[q] + u * (r_node * 2.6)
            ax.text(*lp, label, ha="center", va="center", fontsize=7, zorder=6,
                    bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8))
            continue
        d = pos[r] - pos[q]
        dist = float(np.hypot(*d))
        e = d / dist
        rad = 0.2 if (r, q) in edges else 0.08
        a = pos[q] + r_node * rot(e, -0.3)
        b = pos[r] - r_node * rot(e, 0.3)
        ax.add_patch(FancyArrowPatch(a, b, connectionstyle=f"arc3,rad={rad}",
                                     arrowstyle="-|>", mutation_scale=10, lw=1.0,
                                     color="black", shrinkA=0, shrinkB=0))
        dx, dy = b - a
        mid = (a + b) / 2 + 0.5 * rad * np.array([dy, -dx])
        ax.text(*mid, label, ha="center", va="center", fontsize=7, zorder=6,
                bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8))
    lim = radius + 1.1
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"{dfa.formula}  ({dfa.kind}, {n} states)", fontsize=9)
    return fig
